#!/bin/bash
cd /tmp/xd && . .venv/bin/activate
M="tests/test_bad_input.py tests/test_faults.py tests/test_sweep.py tests/test_runtime.py tests/test_profile.py tests/test_init_from.py"
rm -rf /tmp/ab-c1 /tmp/ab-c2
s=$(date +%s); IMPJAX_CACHE_DIR=/tmp/ab-c1 pytest -q -p no:cacheprovider $M > /tmp/ab-serial.log 2>&1; e=$(date +%s); echo "serial $((e-s)) s" > /tmp/ab.time
s=$(date +%s); IMPJAX_CACHE_DIR=/tmp/ab-c2 pytest -q -p no:cacheprovider -n 2 --dist loadfile $M > /tmp/ab-xdist.log 2>&1; e=$(date +%s); echo "xdist2 $((e-s)) s" >> /tmp/ab.time

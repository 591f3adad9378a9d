#!/bin/bash
cd /tmp/xd
s=$(date +%s)
python3 -m venv .venv && . .venv/bin/activate && pip install -q -e ".[test,render]" > /tmp/xd_install.log 2>&1
m=$(date +%s); echo "install $((m-s)) s" > /tmp/xd.time
export IMPJAX_CACHE_DIR=/tmp/xd-cache
/usr/bin/time -v pytest -q -n auto --maxprocesses 4 --dist loadfile -p no:cacheprovider --junitxml=/tmp/xd-junit.xml --durations=60 > /tmp/xd.log 2> /tmp/xd.err
rc=$?
e=$(date +%s); echo "tests $((e-m)) s rc $rc" >> /tmp/xd.time

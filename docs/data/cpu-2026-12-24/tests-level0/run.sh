#!/bin/bash
cd /work/wt-test
export IMPJAX_CACHE_DIR=/work/cache-cold-l0 PYTHONPATH=/work/wt-test
start=$(date +%s)
/work/main/.venv/bin/python -m pytest -q -p no:cacheprovider --durations=0 --junitxml=/work/runs/tests/junit.xml > /work/runs/tests/pytest.log 2>&1
echo "rc=$? wall=$(( $(date +%s) - start ))" >> /work/runs/tests/pytest.log

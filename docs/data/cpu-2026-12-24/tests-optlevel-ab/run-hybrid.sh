#!/bin/bash
cd /work/wt-test
export PYTHONPATH=/work/wt-test IMPJAX_CACHE_DIR=/work/cache-hyb
rm -rf /work/cache-hyb
start=$(date +%s)
/work/main/.venv/bin/python -m pytest -q -p no:cacheprovider --junitxml=/work/runs/hyb/junit.xml tests/test_eval_records.py tests/test_tasks.py > /work/runs/hyb/pytest.log 2>&1
echo "rc=$? wall=$(( $(date +%s) - start ))" >> /work/runs/hyb/pytest.log

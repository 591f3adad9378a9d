#!/bin/bash
cd /work/wt-test
rm -rf /work/cache-cold-default
export IMPJAX_CACHE_DIR=/work/cache-cold-default PYTHONPATH=/work/wt-test
export IMPJAX_TEST_XLA_OPT_LEVEL=default JAX_LOG_COMPILES=1
start=$(date +%s)
/work/main/.venv/bin/python -m pytest -v -s -p no:cacheprovider -p no:logging --durations=0 --junitxml=/work/runs/tests-default/junit.xml > /work/runs/tests-default/pytest.log 2>&1
echo "rc=$? wall=$(( $(date +%s) - start ))" >> /work/runs/tests-default/pytest.log

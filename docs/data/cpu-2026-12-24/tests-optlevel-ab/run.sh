#!/bin/bash
# The tests' XLA optimisation level, A/B on five modules (compile-heavy and run-heavy), each with
# an empty compile cache, back to back, beside the niced Lift run (as the whole-suite run).
cd /work/wt-test
export PYTHONPATH=/work/wt-test
MODS="tests/test_validation_edges.py tests/test_reproduce.py tests/test_sweep.py tests/test_init_from.py tests/test_eval_records.py"
for level in default 0; do
  rm -rf /work/cache-optab-$level
  start=$(date +%s)
  IMPJAX_TEST_XLA_OPT_LEVEL=$level IMPJAX_CACHE_DIR=/work/cache-optab-$level /work/main/.venv/bin/python -m pytest -q -p no:cacheprovider --junitxml=/work/runs/optab/junit-$level.xml $MODS > /work/runs/optab/pytest-$level.log 2>&1
  echo "rc=$? wall=$(( $(date +%s) - start ))" >> /work/runs/optab/pytest-$level.log
done

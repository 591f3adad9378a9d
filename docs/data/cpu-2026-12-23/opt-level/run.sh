#!/bin/bash
# Cold test time with and without JAX_DISABLE_MOST_OPTIMIZATIONS (LLVM opt level 0, as Flax's
# slow-compile tests): a few of the slowest kinds of test, fresh cache each.
cd /work/optab
while [ ! -f /work/startup-ab/done ] || [ ! -f /work/optab/go ]; do sleep 10; done
SEL=(
  "tests/test_tasks.py::test_random_calls_stay_finite_and_in_scene[door]"
  "tests/test_agent_learning.py"
  "tests/test_eval_records.py"
)
for i in 0 1; do
  for opt in 0 1; do
    rm -rf cache-$i-$opt
    ( cd /work/main && if [ $opt = 1 ]; then export JAX_DISABLE_MOST_OPTIMIZATIONS=1; fi
      IMPJAX_CACHE_DIR=/work/optab/cache-$i-$opt /usr/bin/time -f "%e s wall" \
      /work/main/.venv/bin/python -m pytest -q -p no:cacheprovider --durations=5 "${SEL[$i]}" ) \
      > sel$i-opt$opt.log 2>&1
  done
done
echo done > done

#!/bin/bash
# Door defaults, MJX against the C backend, side by side (same seed, same code), Lift s2 stopped.
cd /work/runs/cback
export IMPJAX_CACHE_DIR=/work/cache-runs
PY=/work/main/.venv/bin/python
$PY -m impjax.cli train --no-progress --time-limit 600 --out mjx > mjx.log 2>&1 &
$PY -m impjax.cli train --no-progress --time-limit 600 --out c --env backend=c > c.log 2>&1 &
wait

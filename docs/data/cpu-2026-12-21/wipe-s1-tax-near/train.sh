#!/bin/bash
# Wipe IMP-HRL seed 1 with coupling_tax + stain_nearest_obs (session 26's 86.7 % configuration), code of 283b8b0
cd /work/runs/wtn1
export XLA_FLAGS=--xla_backend_extra_options=xla_cpu_disable_new_fusion_emitters=true IMPJAX_CACHE_DIR=/work/cache-runs PYTHONPATH=/work/wt-run2
R=""; [ -d wipe-imp-hrl-s1-tax-near/checkpoints ] && R="--resume"
exec nice -n 10 /work/main/.venv/bin/python -m impjax.cli train --task wipe --method imp-hrl --seed 1 --preset cpu --num-envs 32 --eval-envs 20 \
  --env-steps 1000000 --out wipe-imp-hrl-s1-tax-near --env stain_nearest_obs=true --env coupling_tax=true \
  --no-stop-at-success --keep-params-every-steps 51200 --no-progress $R >> wipe-imp-hrl-s1-tax-near.log 2>&1

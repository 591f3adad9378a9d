#!/usr/bin/env bash
# GPU measurements, one piece per device call (each < 9.5 min), results tarred into $OUT.
#
#   bash experiments/gpu_suite.sh PIECE      (on the device machine, repo root, .whl carried)
#
# Since session 33 the default coupling is the tax at w 0.1 (`coupling_tax` on): a piece's
# "default" IMP-HRL run is the tax now, its `--env coupling_tax=true` runs repeat it, and the
# bonus of sessions 16-32 is `--env coupling_tax=false`.
#
# Pieces:
#   learn-lift     Lift IMP-HRL, 3 seeds as replicas, 128 envs: LayerNorm critics with no
#                  temperature cap beside the old cap (max_alpha=2, plain critics), two
#                  processes sharing the GPU; time to the paper's success.
#   learn-door     Door IMP-HRL and MAPLE (LayerNorm critics), 3 seeds, side by side.
#   learn-wipe     Wipe IMP-HRL and MAPLE (LayerNorm critics), 3 seeds, side by side.
#   learn-cleanup  Cleanup IMP-HRL and MAPLE (LayerNorm critics), 3 seeds, side by side.
#   entropy-phase  env steps until uniform-random calls put each task's first stage rewards in
#                  the replay (experiments/entropy_phase.py), at 128 and 2,048 envs.
#   bench          impjax bench on Lift at 4,096/16,384 envs with the MuJoCo C baseline.
#   profile-128    where a training epoch's time goes (impjax train --profile): Lift at 128
#                  envs with the learn-* settings (fast preset, 512 SGD steps, 16k prefill);
#   profile-2048   the same at 2,048 envs with the massive preset; 'profile' runs both
#                  (profile.json, the trace unless it is too large).
#   learner        impjax bench --learner: the SGD step over batch 512..32,768 x widths
#                  256/512/1024 on Lift's sizes (massive preset: LayerNorm critics).
#   learner-train  impjax bench --learner: end-to-end training env steps/s at 1,024/4,096 envs.
#   long-start     detached (setsid) long runs that outlive the call, on a warm machine: Door
#                  IMP-HRL and MAPLE (LayerNorm critics, 3 seeds, 500 s) beside Wipe and
#                  Cleanup x IMP-HRL and MAPLE (seed 0, LayerNorm critics, LONG_LIMIT s of
#                  training, default 1300, then `impjax eval --episodes 100`); six processes
#                  on one GPU. The call waits WAIT s (default 520) and tars a snapshot.
#                  LONG_PIECE=suite-bg instead detaches `impjax reproduce --suite gpu --jobs 6
#                  --suite-only ${SUITE_ONLY:-door}` (the GPU learning suite, six runs at once).
#                  LONG_PIECE=preset-bg: the `cpu` preset (32 envs per seed, the CPU suite's
#                  settings) with many seeds as replicas: Door x IMP-HRL/MAPLE x (LayerNorm
#                  critics, no cap: today's preset | plain critics, max_alpha=2: the old one),
#                  8 seeds each, 150k env steps; Lift x IMP-HRL/MAPLE (today's preset) x the
#                  grasp range (pads: today's default | maple: before session 15), 6
#                  seeds, LONG_LIMIT s. Eight reproduce processes on one GPU.
#                  LONG_PIECE=coupling-bg: the same `cpu`-preset replicas for IMP-HRL's coupling
#                  (session 17): Door (8 seeds, 150k) and Lift (6 seeds, 300k or LONG_LIMIT s) x
#                  (today's default, w 0.3 with couple_unscored | the earlier one, w 0.1 without
#                  it | coupling_weight 0.3 alone), no stop rule: the curves also show whether a
#                  policy keeps its success.
#                  Six reproduce processes on one GPU.
#                  LONG_PIECE=lr-bg: the same replicas for Adam 1e-4 (policy, critics,
#                  temperatures) and for 1e-4 on the policy and temperatures alone (critics
#                  at 3e-4) beside today's 3e-4 (session 18: does a policy keep its success
#                  with slower updates, and at what cost in time to it?). Six processes.
#                  LONG_PIECE=box-bg: the same replicas for the coupling's bonus box at half
#                  MAPLE's falling off 10x as fast (`--env coupling_box_scale=0.5 --env
#                  coupling_box_decay=100`) beside today's whole box (session
#                  19: IMP-HRL's compliant grasps drop the cube when 2-2.5 cm off its centre;
#                  Lift's 100-episode success is 94 % against MAPLE's 98 %), and MAPLE's
#                  replicas. Six processes.
#                  LONG_PIECE=disc-bg: the same replicas at discount 0.95 (IMP-HRL and MAPLE)
#                  beside today's 0.99 (session 19, CPU: Lift s2 first at 90 % at 96k instead of
#                  178k, s1 at 76k instead of 66k). Six processes.
#                  LONG_PIECE=wc-bg: long-bg's four Wipe/Cleanup runs alone (no Door pair), so
#                  each gets a larger share of the GPU (session 18: today's coupling default).
#                  LONG_PIECE=wipe-tau-bg: Wipe IMP-HRL and MAPLE, each at the defaults and
#                  with stain_nearest_obs (session 21: the failures left are scattered
#                  leftovers; session 25 on the CPU: MAPLE 94 % with it, 82 % without, at 270k
#                  env steps; IMP-HRL's default coupling with it untrained), and IMP-HRL with
#                  it and coupling_tax (session 26 on the CPU: 86.7 % on 300 episodes at 1M).
#                  Five processes.
#                  LONG_PIECE=ubonus-bg: `coupling_unscored_bonus` (unscored calls scored as
#                  placed ones) on Wipe IMP-HRL beside today's default, and its Lift/Door
#                  replicas beside today's (session 22: the default pays a scored call 4.5
#                  more, and IMP-HRL's Wipe policy makes no atomic call). Six processes.
#                  LONG_PIECE=cleanup-bg: Cleanup IMP-HRL and MAPLE alone, two processes, so
#                  each gets half the GPU (session 22: Wipe has its CPU runs, Cleanup is 0 %
#                  everywhere and too slow for the CPU at ~25 env steps/s).
#                  LONG_PIECE=cleanup-scale-bg: the same two at 1,024 envs with the `massive`
#                  preset (8 SGD steps of 8,192 rows per vector step, LayerNorm critics, 4M-row
#                  replay, entropy phase 500k env steps), up to MAPLE's 30M env steps: the
#                  128-env runs reached 330k in 1,300 s (session 10, 0 %), a few percent of
#                  MAPLE's budget; here the env budget, not the update count, is the question.
#                  The massive preset's learning is not measured on any task yet (issue 17),
#                  so Lift IMP-HRL runs beside them as the control. Three processes.
#                  LONG_PIECE=cleanup-explore-bg: cleanup-scale-bg's settings with more
#                  exploration after the entropy phase (session 28: at 2M env steps both
#                  methods push the jello box and never grasp the can; the policies give grasp
#                  p < 0.001 and the critics rank a scripted can grasp 45 / 30 below their own
#                  choice (MAPLE's pays more than that choice, IMP-HRL's about as much, and
#                  the states after it pay more still): no grasped states in the replay;
#                  docs/data/h100-2026-12-21/cleanup-scale/probe/). IMP-HRL and
#                  MAPLE with the discrete entropy target at 0.8 of log K (default 0.5), and
#                  IMP-HRL with the entropy phase 1.5M env steps (default 500k). Three processes.
#                  LONG_PIECE=cleanup-long-bg: the two Cleanup runs of cleanup-explore-bg's
#                  findings (session 29, docs/data/h200-2026-12-21/cleanup-explore/) as long as
#                  the card allows: MAPLE at the 0.8 log K target (it began to grasp the can at
#                  1.64M env steps and succeeded 2 % at 2M), and IMP-HRL at the same target with
#                  `coupling_tax` (at the default coupling the reach and push it repeats after the
#                  jello push earn a +4.0 compliance bonus a call, as much as the task pays, and
#                  the scripted can grasp at the policy's stiffness holds the can in 3 of 16).
#                  Two processes, curve evals every 262,144 env steps (3 processes with one every
#                  65,536 spent about half of each run's wall-clock in evals).
#                  LONG_PIECE=cleanup-continue-bg: session 29's two ent08 Cleanup runs trained on
#                  from their last params (`impjax train --init-from`, carry [".whl-min",
#                  ".init"]: .init/cleanup-{maple,imp-hrl}-s0-ent08/ hold their config.json,
#                  metrics.jsonl and params/ from docs/data/h200-2026-12-21/cleanup-explore/),
#                  fresh replay, the entropy schedule off (its high-entropy phase is behind
#                  them): MAPLE as it was (it grasped the can from 1.64M env steps, 2 % at 2M),
#                  IMP-HRL with `coupling_tax` (whether the policy that idles at a keypoint for
#                  the bonus moves on to the can once the bonus is gone; TAX_W=0.1 sets the
#                  tax's own weight on placed calls, `coupling_tax_weight`: pass it, since at
#                  w 0.3 the stiff grasp that holds the can pays less than the idle reach, 3.12
#                  against 3.31, and at 0.1 1.6 more, docs/data/cpu-2026-12-23/cleanup-probe-tax/). Two processes, curve
#                  evals every 262,144 env steps; env steps count from 0 again (config.json's
#                  init_from has the source's 2.0M / 1.9M). On the CPU a warm start from params
#                  alone cost a Wipe policy success at first (68 % -> 20-42 % in 8-16k env
#                  steps, session 30): read the first evals as a dip, and pass CKPT_RUN to the
#                  last long-wait so that the next session resumes exactly instead.
#                  LONG_PIECE=cleanup-control-bg: its IMP-HRL run at the default coupling alone
#                  (the control for the tax; one process).
#                  LONG_PIECE=wipe-scale-bg: Wipe at 1,024 envs (`massive`, seed SEED, default
#                  0, three processes): IMP-HRL at the defaults (the tax at 0.1), with the bonus
#                  (`coupling_tax=false`, the default before session 33) and MAPLE. Session 33,
#                  seed 0, 950 s each: 92 / 49 / 85 % on 100 episodes (paper: IMP-HRL 86 %).
#                  LONG_PIECE=scale-s1-bg: Wipe seed SEED (default 1) at 1,024 envs, IMP-HRL at
#                  the defaults and MAPLE, beside Cleanup IMP-HRL seed 0 in one command at the
#                  defaults with `--sac target_entropy_factor_s=0.8` (three processes, as
#                  wipe-scale-bg, so that the env steps per second compare).
#                  LONG_PIECE=cleanup-one-bg: Cleanup IMP-HRL seeds 0 and 1, one command
#                  each at the defaults with target_entropy_factor_s=0.8 (two processes;
#                  session 38, H200, LONG_LIMIT 1100 and a 240 s `--resume` on the warm
#                  machine: s1 87 %, s0 47 % on 100 episodes). METHOD=maple runs MAPLE
#                  (session 39, the same with a 220 s resume: s0 91 %, s1 78 %). METHOD=case1
#                  (stiffness action and adaptive controller, no coupling) asks whether the
#                  coupling is what delays IMP-HRL's grasp of the can (docs/results.md
#                  "Session 39"; not run yet).
#                  LONG_PIECE=sgd-cost-bg: `cpu`-preset replicas (Door 8 seeds, Lift 6) at
#                  today's settings, at 64 SGD steps per epoch and at batch 128: half the SGD
#                  compute per env step, which the 2-core main command needs to fit 20 min.
#                  (Session 38 measured it on the CPU instead, five Door seeds on one machine:
#                  ~1.4x the default's env steps; docs/results.md "Session 38".)
#                  LONG_PIECE=wipe-w-bg: the coupling's size on Wipe: IMP-HRL at today's w 0.3
#                  with the unscored term, at the earlier default (w 0.1, placed primitives
#                  only), the coupling-free ablation case1 and MAPLE, seed 0 each (session 22:
#                  the coupling pays a scored Wipe call 4.5 more than an atomic one, and IMP-HRL
#                  learns Wipe ~3x later than case1 and MAPLE on the CPU). Four processes.
#                  LONG_PIECE=tax-bg: `coupling_tax` (placed calls pay the stiffness term as
#                  unscored ones do, no bonus; session 23) on Wipe IMP-HRL beside today's
#                  default, and its Lift/Door replicas beside today's. Six processes.
#   long-wait      (the next calls, within the machine's 30 s warm window) wait up to WAIT s
#                  or until the long runs are done, then tar a snapshot; the last one (the runs
#                  done) adds each run's latest params as RUN-params.tgz, and with CKPT_RUN=NAME
#                  that run's folder with its latest full-state checkpoint in 15 MiB parts
#                  (NAME-ckpt.tgz.part-*), so that a later session can --resume it exactly.
#   lift-tax-quick Lift IMP-HRL at 1,024 envs (`massive` preset, seed 0) with `coupling_tax` beside
#                  the default coupling (long_train: two processes, QUICK_LIMIT s each, default
#                  220, no stop rule, env steps to 90 % from the curve; then 100 episodes each):
#                  whether the tax learns Lift at scale (session 29: Door, Wipe and CPU Lift
#                  records, none at 1,024 envs). ~6.5 min.
#   scaling-N      N = 128 | 512 | 2048 | 8192: Lift IMP-HRL, massive preset, 3 seeds as
#                  replicas, 6 min of training with --stop-at-success: wall-clock and env
#                  steps to the paper's success, scaling.json (experiments/scaling.py);
#                  'scaling' runs all four sizes with 70 s each (a quick look only).
# Every piece writes its logs and reproduce folders (results/, report) into one tarball.
set -uo pipefail
PIECE=${1:?piece}
OUT=${OUT:-/tmp/out}
mkdir -p "$OUT"
# Installed once per machine: a later call must not rewrite /tmp/site under the detached runs.
# WHEELS: the carried wheel folder (default .whl): mujoco 4.0.1, mujoco-core, mujoco-mjx 3.17.0,
# brax 0.14.2, tensorboardx, trimesh, ml-collections, jaxopt (18.5 MB; the image has jax, flax,
# optax, orbax). The tracked tree plus those must stay under the device's 64 MiB: carry
# .whl-min, the same with mujoco/mjx/test_data/ zipped out of the mjx wheel (`zip -d`, 12.0 MB;
# also brax/experimental/, brax's *_test.py, trimesh's viewer.zip: 11.7 MB), as WHEELS=.whl-min.
# The tracked tree is 56.8 MB (2026-12-21, session 22), 54.4 MB of it docs/data, so with
# .whl-min (11.8 MB) and tar's per-file overhead a call is refused as over 64 MiB. No piece reads
# docs/data: move it aside for the session's device calls and back before any commit
# (`mkdir -p /work/hold && mv docs/data /work/hold/`, then `mv /work/hold/data docs/`).
if [ ! -f /tmp/site/.impjax-installed ]; then
  python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --upgrade \
    --target /tmp/site "${WHEELS:-.whl}"/*.whl >/dev/null 2>&1 || { echo "wheel install failed"; exit 3; }
  touch /tmp/site/.impjax-installed
fi
export PYTHONPATH=/tmp/site:$PWD PYTHONUNBUFFERED=1
export IMPJAX_CACHE_DIR=/tmp/jaxcache
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader | tee "$OUT/gpu.txt"
python3 -c "import impjax, envs_mjx, jax, mujoco, brax, flax, optax; print('jax', jax.__version__,
'mujoco', mujoco.__version__, 'flax', flax.__version__, 'optax', optax.__version__, jax.devices())" \
  | tee -a "$OUT/gpu.txt" || exit 4
W=/tmp/work
mkdir -p $W

# Common reproduce settings: 128 envs per seed, 4 SGD steps per 16 env steps, eval every ~10k
# env steps on 20 episodes, the paper's success target, a wall-clock cap that fits the call.
common=(--seeds 3 --num-envs 128 --sac updates_per_epoch=512 --sac prefill_env_steps=16384
  --stop-at-success --curve-episodes 20 --success-episodes 20 --force-episodes 100
  --no-progress)
run2() {  # two reproduce runs side by side, each with ~45 % of the GPU memory
  local limit=$1 a=$2 b=$3
  shift 3
  # `timeout` keeps the piece inside its call so the tarball is always written.
  XLA_PYTHON_CLIENT_MEM_FRACTION=${MEMF:-0.45} timeout $((limit + 200)) python3 -m impjax.cli reproduce \
    "${common[@]}" --time-limit "$limit" --out $W/$a $A_ARGS >$W/$a.log 2>&1 &
  XLA_PYTHON_CLIENT_MEM_FRACTION=${MEMF:-0.45} timeout $((limit + 200)) python3 -m impjax.cli reproduce \
    "${common[@]}" --time-limit "$limit" --out $W/$b $B_ARGS >$W/$b.log 2>&1 &
  wait
  tail -n 5 $W/$a.log $W/$b.log
}

# long_train's size and learner: 128 envs, `fast` with 4 SGD steps of 512 per 16 env steps and
# LayerNorm critics (the session-10 H100 runs). A piece may set its own.
LT_BASE=(--num-envs 128 --preset fast --sac updates_per_epoch=512 --sac prefill_env_steps=16384
  --sac q_layer_norm=true --env-steps 3000000)
# The 1,024-env pieces' size: the `massive` preset, a budget that only --time-limit ends, curve
# evals every 262,144 env steps.
LT_MASSIVE=(--num-envs 1024 --preset massive --env-steps 30000000 --eval-every-steps 262144)
long_train() {  # task method [suffix train-args...]: one long Wipe/Cleanup run (seed SEED,
  # default 0), then its eval
  local t=$1 m=$2 d=$W/$1-$2-s${SEED:-0}${3:-}
  shift 2
  [ $# -gt 0 ] && shift
  XLA_PYTHON_CLIENT_MEM_FRACTION=0.12 timeout $((LONG_LIMIT + 300)) python3 -m impjax.cli train \
    --task $t --method $m --seed ${SEED:-0} "${LT_BASE[@]}" --no-stop-at-success \
    --time-limit $LONG_LIMIT --eval-envs 20 --no-progress --out $d "$@" \
    >$d.log 2>&1
  XLA_PYTHON_CLIENT_MEM_FRACTION=0.12 timeout 400 python3 -m impjax.cli eval $d --episodes 100 \
    >>$d.log 2>&1
  # Wipe: the markers its failures leave and where its late strokes aim (the CPU run's finding:
  # docs/results.md, session 21).
  [ $t = wipe ] && XLA_PYTHON_CLIENT_MEM_FRACTION=0.12 timeout 300 python3 -m \
    experiments.wipe_leftovers $d --episodes 40 --json $d/leftovers.json >>$d.log 2>&1
  return 0
}
long_run_dirs() {  # the run folders long_train writes (Wipe, Cleanup, the massive Lift control)
  for d in $W/wipe-* $W/cleanup-* $W/lift-*-massive; do [ -d "$d" ] && echo "$d"; done
}
long_status() {
  for f in $W/*.log; do echo "== $f"; tail -2 "$f" | cut -c1-220; done
  nvidia-smi --query-gpu=utilization.gpu,memory.used --format=csv,noheader
  # Wipe/Cleanup curves so far against the paper (a table, $W/curves/*.png; they come back).
  runs=$(for d in $(long_run_dirs); do [ -f "$d/metrics.jsonl" ] && echo "$d"; done)
  [ -n "$runs" ] && python3 -m experiments.task_curves $runs --out $W/curves 2>&1 | tail -n 12
  return 0
}
long_wipe_cleanup() {  # the four Wipe/Cleanup x IMP-HRL/MAPLE runs, detached together
  for t in wipe cleanup; do for m in imp-hrl maple; do long_train $t $m & done; done
}
detached_done() {  # a detached piece's end: every run finished, the marker long-wait polls for
  wait
  touch $W/ALL_DONE
  exit 0
}
LONG_LIMIT=${LONG_LIMIT:-1300}

variant_replicas() {  # NAME ARGS [NAME ARGS ...]: IMP-HRL `cpu`-preset replicas per variant
  # Door 8 seeds x 150k and Lift 6 seeds x 300k env steps (or LONG_LIMIT s), no stop rule: the
  # curve past the first success shows whether the policy keeps it (Lift's CPU runs swing
  # 0.56-1.00 after it, docs/data/cpu-2026-12-18/keep/). Two reproduce processes per variant.
  local pc=(--preset cpu --num-envs 32 --curve-episodes 32 --success-episodes 100
    --force-episodes 100 --success-target 0.9 --no-progress --methods imp-hrl)
  while [ $# -ge 2 ]; do
    local variant=$1 args
    read -ra args <<<"$2"
    shift 2
    XLA_PYTHON_CLIENT_MEM_FRACTION=0.12 timeout 1500 python3 -m impjax.cli reproduce "${pc[@]}" \
      --tasks door --seeds 8 --env-steps 150000 "${args[@]}" --out $W/door-$variant \
      >$W/door-$variant.log 2>&1 &
    XLA_PYTHON_CLIENT_MEM_FRACTION=0.12 timeout $((LONG_LIMIT + 300)) python3 -m impjax.cli \
      reproduce "${pc[@]}" --tasks lift --seeds 6 --env-steps 300000 "${args[@]}" \
      --time-limit $LONG_LIMIT --out $W/lift-$variant >$W/lift-$variant.log 2>&1 &
  done
  detached_done
}

case $PIECE in
  long-bg)  # the detached job of long-start
    MEMF=0.12 A_ARGS="--tasks door --methods imp-hrl --sac q_layer_norm=true" \
    B_ARGS="--tasks door --methods maple --sac q_layer_norm=true" \
      run2 500 door-imp-hrl door-maple &
    long_wipe_cleanup
    detached_done ;;
  wc-bg)  # the detached job of LONG_PIECE=wc-bg long-start: long-bg without its Door pair
    long_wipe_cleanup
    detached_done ;;
  wipe-tau-bg)  # the detached job of LONG_PIECE=wipe-tau-bg long-start: Wipe, SPEC's observation
    # against stain_nearest_obs's (docs/results.md "Session 21"), and MAPLE
    long_train wipe imp-hrl &
    long_train wipe imp-hrl -nearest --env stain_nearest_obs=true &
    long_train wipe maple &
    long_train wipe maple -nearest --env stain_nearest_obs=true &
    long_train wipe imp-hrl -tax-nearest --env stain_nearest_obs=true --env coupling_tax=true &
    detached_done ;;
  cleanup-scale-bg)  # the detached job of LONG_PIECE=cleanup-scale-bg long-start
    LT_BASE=(--num-envs 1024 --preset massive --env-steps 30000000)
    long_train cleanup imp-hrl -massive &
    long_train cleanup maple -massive &
    long_train lift imp-hrl -massive &  # the control: Lift learns at 128 envs by ~76k env steps
    detached_done ;;
  cleanup-explore-bg)  # the detached job of LONG_PIECE=cleanup-explore-bg long-start
    LT_BASE=(--num-envs 1024 --preset massive --env-steps 30000000)
    long_train cleanup imp-hrl -ent08 --sac target_entropy_factor_s=0.8 &
    long_train cleanup maple -ent08 --sac target_entropy_factor_s=0.8 &
    long_train cleanup imp-hrl -phase1500k --sac entropy_schedule_env_steps=1500000 &
    detached_done ;;
  cleanup-long-bg)  # the detached job of LONG_PIECE=cleanup-long-bg long-start
    LT_BASE=("${LT_MASSIVE[@]}")
    long_train cleanup maple -ent08 --sac target_entropy_factor_s=0.8 &
    long_train cleanup imp-hrl -ent08-tax --sac target_entropy_factor_s=0.8 --env coupling_tax=true &
    detached_done ;;
  cleanup-continue-bg | cleanup-control-bg)  # the detached jobs of those LONG_PIECEs
    LT_BASE=("${LT_MASSIVE[@]}"
      --sac target_entropy_factor_s=0.8 --sac entropy_schedule_env_steps=0)
    if [ "$PIECE" = cleanup-control-bg ]; then  # the tax's control: IMP-HRL, default coupling
      long_train cleanup imp-hrl -ent08-default-cont \
        --init-from ${INIT_DIR:-.init}/cleanup-imp-hrl-s0-ent08 &
    else
      long_train cleanup maple -ent08-cont --init-from ${INIT_DIR:-.init}/cleanup-maple-s0-ent08 &
      # TAX_W=0.1: the tax's own weight on placed calls (coupling_tax_weight, session 31).
      long_train cleanup imp-hrl -ent08-tax${TAX_W:+$TAX_W}-cont --env coupling_tax=true \
        ${TAX_W:+--env coupling_tax_weight=$TAX_W} \
        --init-from ${INIT_DIR:-.init}/cleanup-imp-hrl-s0-ent08 &
    fi
    detached_done ;;
  cleanup-bg)  # the detached job of LONG_PIECE=cleanup-bg long-start: Cleanup, both methods
    long_train cleanup imp-hrl &
    long_train cleanup maple &
    detached_done ;;
  suite-bg)  # the detached job of LONG_PIECE=suite-bg long-start
    timeout $((LONG_LIMIT + 300)) python3 -m impjax.cli reproduce --suite gpu --jobs 6 \
      --suite-only "${SUITE_ONLY:-door}" --out $W/suite-gpu --no-progress >$W/suite-gpu.log 2>&1
    detached_done ;;
  preset-bg)  # the detached job of LONG_PIECE=preset-bg long-start
    pc=(--preset cpu --num-envs 32 --curve-episodes 32 --success-episodes 100
      --force-episodes 100 --success-target 0.9 --no-progress)
    old_preset=(--sac q_layer_norm=false --sac max_alpha=2.0)
    for m in imp-hrl maple; do
      XLA_PYTHON_CLIENT_MEM_FRACTION=0.1 timeout 1500 python3 -m impjax.cli reproduce "${pc[@]}" \
        --tasks door --methods $m --seeds 8 --env-steps 150000 --out $W/door-$m-ln \
        >$W/door-$m-ln.log 2>&1 &
      XLA_PYTHON_CLIENT_MEM_FRACTION=0.1 timeout 1500 python3 -m impjax.cli reproduce "${pc[@]}" \
        --tasks door --methods $m --seeds 8 --env-steps 150000 "${old_preset[@]}" \
        --out $W/door-$m-old >$W/door-$m-old.log 2>&1 &
      # Lift's grasp range: the pads' (today's default) | MAPLE's (before session 15).
      for range in pads maple; do
        grasp=()
        [ $range = maple ] && grasp=(--env 'grasp_push_xyz_bounds=[[-0.3,-0.3,0.8],[0.15,0.3,0.85]]')
        XLA_PYTHON_CLIENT_MEM_FRACTION=0.1 timeout $((LONG_LIMIT + 300)) python3 -m impjax.cli \
          reproduce "${pc[@]}" --tasks lift --methods $m --seeds 6 --env-steps 1000000 \
          "${grasp[@]}" --stop-at-success --time-limit $LONG_LIMIT \
          --out $W/lift-$m-$range >$W/lift-$m-$range.log 2>&1 &
      done
    done
    detached_done ;;
  coupling-bg)  # the detached job of LONG_PIECE=coupling-bg long-start
    variant_replicas default "" w01 "--env couple_unscored=false --env coupling_weight=0.1" \
      w03 "--env couple_unscored=false" ;;
  box-bg)  # the detached job of LONG_PIECE=box-bg long-start
    # MAPLE's replicas beside them (a later --methods wins): the success it is compared with.
    variant_replicas default "" box05 "--env coupling_box_scale=0.5 --env coupling_box_decay=100" \
      maple "--methods maple" ;;
  disc-bg)  # the detached job of LONG_PIECE=disc-bg long-start
    variant_replicas default "" g095 "--sac discount=0.95" \
      maple-g095 "--methods maple --sac discount=0.95" ;;
  ubonus-bg)  # the detached job of LONG_PIECE=ubonus-bg long-start: unscored calls scored as
    # placed ones (docs/design.md, session 22) on Wipe beside today's, and Lift/Door replicas
    long_train wipe imp-hrl &
    long_train wipe imp-hrl -ubonus --env coupling_unscored_bonus=true &
    variant_replicas default "" ubonus "--env coupling_unscored_bonus=true" ;;
  wipe-scale-bg)  # LONG_PIECE=wipe-scale-bg: Wipe at 1,024 envs (never run at that size)
    LT_BASE=("${LT_MASSIVE[@]}")
    long_train wipe imp-hrl -massive &  # the default: the tax at 0.1 since session 33
    long_train wipe imp-hrl -bonus-massive --env coupling_tax=false &
    long_train wipe maple -massive &
    detached_done ;;
  scale-s1-bg)  # LONG_PIECE=scale-s1-bg: Wipe seed SEED (default 1) at 1,024 envs, both
    # methods, beside Cleanup IMP-HRL seed 0 trained in one command at the defaults (the tax at
    # 0.1) with the discrete entropy target 0.8 log K (session 29's exploration finding)
    LT_BASE=("${LT_MASSIVE[@]}")
    SEED=${SEED:-1} long_train wipe imp-hrl -massive &
    SEED=${SEED:-1} long_train wipe maple -massive &
    SEED=0 long_train cleanup imp-hrl -ent08-massive --sac target_entropy_factor_s=0.8 &
    detached_done ;;
  cleanup-one-bg)  # LONG_PIECE=cleanup-one-bg: Cleanup IMP-HRL seeds 0 and 1, each in one
    # command at the defaults with `--sac target_entropy_factor_s=0.8` (scale-s1-bg's Cleanup
    # run, two processes on the card, LONG_LIMIT s each: session 36's 950 s reached 50 %)
    # METHOD=maple: the same for MAPLE (session 32's MAPLE reached 93 % in two commands).
    LT_BASE=("${LT_MASSIVE[@]}")
    for s in 0 1; do
      SEED=$s long_train cleanup "${METHOD:-imp-hrl}" -ent08-massive \
        --sac target_entropy_factor_s=0.8 &
    done
    detached_done ;;
  wipe-w-bg)  # the detached job of LONG_PIECE=wipe-w-bg long-start
    long_train wipe imp-hrl &
    long_train wipe imp-hrl -w01 --env coupling_weight=0.1 --env couple_unscored=false &
    long_train wipe case1 &
    long_train wipe maple &
    detached_done ;;
  tax-bg)  # the detached job of LONG_PIECE=tax-bg long-start
    long_train wipe imp-hrl &
    long_train wipe imp-hrl -tax --env coupling_tax=true &
    variant_replicas default "" tax "--env coupling_tax=true" ;;
  sgd-cost-bg)  # the detached job of LONG_PIECE=sgd-cost-bg long-start: the `cpu` preset with
    # half its SGD compute per env step, two ways (the README's main command is SGD-bound on 2
    # cores: docs/benchmarks.md "Session 37"), beside today's
    variant_replicas default "" u64 "--sac updates_per_epoch=64" b128 "--sac batch_size=128" ;;
  lr-bg)  # the detached job of LONG_PIECE=lr-bg long-start
    variant_replicas default "" lr1e-4 \
      "--sac policy_learning_rate=1e-4 --sac q_learning_rate=1e-4 --sac alpha_learning_rate=1e-4" \
      pi1e-4 "--sac policy_learning_rate=1e-4 --sac alpha_learning_rate=1e-4" ;;
  long-start)
    setsid nohup bash experiments/gpu_suite.sh "${LONG_PIECE:-long-bg}" >$W/long-bg.out 2>&1 \
      </dev/null &
    sleep "${WAIT:-520}"
    long_status ;;
  long-wait)
    for _ in $(seq "$(( ${WAIT:-540} / 10 ))"); do [ -f $W/ALL_DONE ] && break; sleep 10; done
    long_status
    if [ -f $W/ALL_DONE ]; then
      for d in $(long_run_dirs) $W/suite-gpu/*; do  # each run's latest params, a tarball each
        [ -d "$d/params" ] || continue
        s=$(ls "$d/params" | sort -n | tail -1)
        tar -C $W -czf "$OUT/$(basename "$d")-params.tgz" "${d#$W/}/params/$s"
      done
      # CKPT_RUN=NAME: that run's whole folder but tb/ and best/ (latest full-state checkpoint:
      # replay, optimisers, envs) in parts of 15 MiB, for an exact --resume in a later session
      # (`cat NAME-ckpt.tgz.part-* | tar -xz`; a warm start from params alone loses success at
      # first, docs/results.md "Session 30").
      if [ -n "${CKPT_RUN:-}" ] && [ -d "$W/$CKPT_RUN/checkpoints" ]; then
        older=$(ls "$W/$CKPT_RUN/checkpoints" | sort -n | head -n -1)
        tar -C $W -cz --exclude=tb --exclude=best $(for n in $older; do
          echo "--exclude=$CKPT_RUN/checkpoints/$n"; done) "$CKPT_RUN" |
          split -b 15m - "$OUT/$CKPT_RUN-ckpt.tgz.part-"
      fi
    fi ;;
  lift-tax-quick)  # long_train's runs, short: the whole QUICK_LIMIT each, then 100 episodes
    LONG_LIMIT=${QUICK_LIMIT:-220}
    LT_BASE=(--num-envs 1024 --preset massive --env-steps 30000000)
    long_train lift imp-hrl -default-massive &
    long_train lift imp-hrl -tax-massive --env coupling_tax=true &
    wait
    long_status ;;
  learn-lift)
    A_ARGS="--tasks lift --methods imp-hrl --sac q_layer_norm=true" \
    B_ARGS="--tasks lift --methods imp-hrl --sac max_alpha=2.0" \
      run2 300 lift-ln lift-cap ;;
  learn-door | learn-wipe | learn-cleanup)
    t=${PIECE#learn-}
    A_ARGS="--tasks $t --methods imp-hrl --sac q_layer_norm=true" \
    B_ARGS="--tasks $t --methods maple --sac q_layer_norm=true" \
      run2 300 $t-imp-hrl $t-maple ;;
  entropy-phase)
    for n in 128 2048; do
      python3 -m experiments.entropy_phase --num-envs $n --env-steps 400000 \
        --json $W/entropy-phase-$n.json 2>&1 | tee $W/entropy-phase-$n.log
    done ;;
  bench)
    python3 -m impjax.cli bench --task lift --num-envs 4096,16384 --no-primitive --repeats 2 \
      --steps 4 --json $W/bench-lift.json 2>&1 | tee $W/bench.log | tail -30 ;;
  profile | profile-128 | profile-2048)
    # Each run bounded by `timeout` so the piece fits a call; profile.json is written after
    # the last epoch, the trace once its epochs are done.
    if [ "$PIECE" != profile-2048 ]; then  # 8 epochs of 2,048 env steps, evals as learn-*
      timeout 270 python3 -m impjax.cli train --task lift --num-envs 128 --preset fast \
        --sac updates_per_epoch=512 --sac prefill_env_steps=16384 --env-steps 32768 \
        --eval-envs 20 --stop-at-success none --no-progress --out $W/run-128 \
        --profile $W/profile-128 --profile-trace-epochs 1 >$W/profile-128.log 2>&1
      tail -4 $W/profile-128.log
    fi
    if [ "$PIECE" != profile-128 ]; then  # 6 epochs of 32,768 env steps, an eval every 2
      timeout 270 python3 -m impjax.cli train --task lift --num-envs 2048 --preset massive \
        --sac prefill_env_steps=131072 \
        --env-steps 327680 --eval-every 2 --eval-envs 20 --stop-at-success none --no-progress \
        --out $W/run-2048 --profile $W/profile-2048 --profile-trace-epochs 1 \
        >$W/profile-2048.log 2>&1
      tail -4 $W/profile-2048.log
    fi
    for d in $W/profile-*/trace; do  # keep the tarball small: drop a large trace's xplane
      [ -d "$d" ] && [ "$(du -sm "$d" | cut -f1)" -gt 6 ] && find "$d" -name '*.xplane.pb' -delete
      [ -d "$d" ] && [ "$(du -sm "$d" | cut -f1)" -gt 6 ] && rm -rf "$d" && echo "dropped $d (too large)"
    done
    rm -rf $W/run-*/params $W/run-*/best ;;
  learner)
    timeout 540 python3 -m impjax.cli bench --learner --task lift \
      --batch-sizes 512,1024,2048,4096,8192,16384,32768 --widths 256,512,1024 --repeats 3 \
      --json $W/learner.json 2>&1 | tee $W/learner.log | tail -30 ;;
  learner-train)
    timeout 540 python3 -m impjax.cli bench --learner --task lift --batch-sizes none \
      --num-envs 1024,4096 --train-epochs 4 --json $W/learner-train.json 2>&1 \
      | tee $W/learner-train.log | tail -12 ;;
  scaling | scaling-128 | scaling-512 | scaling-2048 | scaling-8192)
    if [ "$PIECE" = scaling ]; then sizes="128 512 2048 8192" limit=70; else
      sizes=${PIECE#scaling-} limit=360; fi
    for n in $sizes; do
      python3 -m impjax.cli reproduce --tasks lift --methods imp-hrl --seeds 3 --num-envs $n \
        --preset massive --env-steps 100000000 --stop-at-success --time-limit $limit \
        --curve-episodes 20 --success-episodes 20 --force-episodes 20 --no-progress \
        --out $W/scaling-$n >$W/scaling-$n.log 2>&1
      tail -3 $W/scaling-$n.log
    done
    rm -rf $W/scaling-*/params
    python3 -m experiments.scaling $W/scaling-* --device "$(head -1 $OUT/gpu.txt)" \
      --json $W/scaling.json ;;
  *) echo "unknown piece $PIECE"; exit 2 ;;
esac
# Results without checkpoints or params (small: a tarball over 16 MiB does not come back), one
# tarball.
tar -C $W --exclude='checkpoints' --exclude='tb' --exclude='*/params/*' --exclude='*/best/*' \
  -czf "$OUT/$PIECE.tgz" . && ls -la "$OUT"

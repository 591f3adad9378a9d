"""``impjax train``: train IMP-HRL, MAPLE or an ablation on a task, with logs and checkpoints.

Bare ``impjax train`` runs the small CPU default (Door, IMP-HRL, 32 envs, stop at 95 % eval
success) that the README's first command uses. Everything lands in the run folder (``--out``):
config.json, metrics.jsonl, TensorBoard logs (tb/), full-state checkpoints at every eval
(checkpoints/) and agent parameters (params/). ``--resume`` continues an interrupted run from
its last checkpoint.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import math
import os
import sys
import time
from typing import Any

from impjax import validation as v
from impjax.cli_args import parse_overrides
from impjax.run_logging import (
  BestEval,
  LazyRunLogger,
  best_success,
  supersede_rows,
  walltime_at,
)

# The README's main command: Door (it learns on every seed within minutes on 2 cores), the
# device's preset (`cpu` on a CPU), stop at 95 % eval success or after 200k env steps.
DEFAULTS = dict(
  task="door",
  method="imp-hrl",
  preset="auto",
  num_envs=32,
  env_steps=200_000,
  stop_at_success=0.95,
)


def add_arguments(p: argparse.ArgumentParser) -> None:
  p.add_argument("--task", default=DEFAULTS["task"], help="lift | door | wipe | cleanup")
  p.add_argument(
    "--method", default=DEFAULTS["method"], help="imp-hrl | maple | case1 | case2 | case3"
  )
  p.add_argument(
    "--preset",
    default=DEFAULTS["preset"],
    help="SAC preset: auto (cpu on a CPU, else fast) | cpu | fast | paper",
  )
  p.add_argument("--num-envs", type=int, default=DEFAULTS["num_envs"])
  p.add_argument("--seed", type=int, default=0)
  p.add_argument(
    "--env-steps",
    type=int,
    default=None,
    help=f"low-level control steps over all envs, prefill included (default "
    f"{DEFAULTS['env_steps']}; with --resume: extend the run to this many)",
  )
  p.add_argument(
    "--eval-every",
    type=int,
    default=None,
    help="epochs between evals/checkpoints (default: the preset's eval_every_env_steps)",
  )
  p.add_argument(
    "--eval-every-steps",
    type=int,
    default=None,
    metavar="ENV_STEPS",
    help="env steps between evals/checkpoints, rounded to whole epochs (instead of --eval-every)",
  )
  p.add_argument("--eval-envs", type=int, default=32, help="episodes per eval")
  p.add_argument("--out", default=None, help="run folder (default runs/TASK-METHOD-sSEED)")
  p.add_argument("--resume", action="store_true", help="continue the run in --out")
  p.add_argument("--beta", type=float, default=None, help="adaptive law beta override")
  p.add_argument("--gamma", type=float, default=None, help="adaptive law gamma override")
  p.add_argument(
    "--env",
    action="append",
    default=[],
    metavar="KEY=VALUE",
    help="env override (repeatable), e.g. --env horizon=100",
  )
  p.add_argument(
    "--sac",
    action="append",
    default=[],
    metavar="KEY=VALUE",
    help="SAC config override (repeatable), e.g. --sac batch_size=1024",
  )
  p.add_argument(
    "--stop-at-success",
    type=float,
    default=DEFAULTS["stop_at_success"],
    metavar="FRACTION",
    help="stop once an eval's success rate reaches FRACTION "
    f"(default {DEFAULTS['stop_at_success']})",
  )
  p.add_argument(
    "--no-stop-at-success",
    dest="stop_at_success",
    action="store_const",
    const=None,
    help="train the whole --env-steps budget whatever the eval success",
  )
  p.add_argument(
    "--time-limit", type=float, default=None, metavar="SECONDS", help="stop after this wall-clock"
  )
  p.add_argument("--no-progress", action="store_true", help="plain log lines, no progress bar")
  p.add_argument(
    "--distributed",
    action="store_true",
    help="multi-host: call jax.distributed.initialize() first (reads JAX_COORDINATOR_ADDRESS, "
    "JAX_NUM_PROCESSES, JAX_PROCESS_ID)",
  )


# The old private name, kept while scripts still import it (experiments/bench.py).
_parse_kv = parse_overrides


def _error(msg: str) -> int:
  print(f"impjax train: error: {msg}", file=sys.stderr)
  return 2


# What each run setting allows; flags in UNSET are None when not given.
RUN_CHECKS: dict[str, v.Kind] = {
  "num_envs": v.POSITIVE_INT,
  "seed": v.SEED,
  "env_steps": v.POSITIVE_INT,
  "eval_every": v.POSITIVE_INT,
  "eval_every_steps": v.POSITIVE_INT,
  "eval_envs": v.POSITIVE_INT,
  "beta": v.NON_NEGATIVE,
  "gamma": v.NON_NEGATIVE,
  "stop_at_success": v.PROBABILITY,
  # 0 is valid: stop after the first epoch (startup benchmarks use it).
  "time_limit": v.NON_NEGATIVE,
}
UNSET = (
  "env_steps",
  "eval_every",
  "eval_every_steps",
  "beta",
  "gamma",
  "stop_at_success",
  "time_limit",
)


def build_configs(run_cfg: dict) -> tuple[Any, Any]:
  """(TaskConfig, SACConfig) of a run's settings, checked; builds no env and starts no JAX."""
  import envs_mjx
  from impjax.agents import config as sac_config

  if "method" in run_cfg["env_overrides"]:
    raise ValueError("--env method=... is not an env option here: use --method")
  if run_cfg["preset"] != "auto" and run_cfg["preset"] not in sac_config.PRESETS:
    # Before the env: the cheaper message first.
    raise ValueError(
      f"unknown SAC preset {run_cfg['preset']!r}; valid: auto, {', '.join(sac_config.PRESETS)}"
    )
  env_cfg = envs_mjx.default_config(
    run_cfg["task"], method=run_cfg["method"], **run_cfg["env_overrides"]
  )
  sac = sac_config.get_config(run_cfg["preset"], **run_cfg["sac_overrides"])
  if "prefill_env_steps" not in run_cfg["sac_overrides"]:
    # A short run should not spend its whole budget prefilling: cap it at a tenth.
    sac = sac.replace(prefill_env_steps=min(sac.prefill_env_steps, run_cfg["env_steps"] // 10))
  return env_cfg, sac


def check_devices(num_envs: int, sac: Any, device_count: int) -> None:
  """Envs, batch and replay are split over devices: each must split evenly (before any work)."""
  v.check_divisible(
    {
      "--num-envs": num_envs,
      "batch_size": sac.batch_size,
      "replay_capacity": sac.replay_capacity,
    },
    device_count,
  )
  if sac.replay_capacity < num_envs:
    raise ValueError(
      f"replay_capacity={sac.replay_capacity} is below --num-envs {num_envs}; raise it"
    )


def _saved_settings(saved: dict) -> None:
  """A resumed run's config.json must still describe a valid run (it may have been edited)."""
  missing = [k for k in ("task", "method", "preset", "num_envs", "env_steps") if k not in saved]
  if missing:
    raise ValueError(f"config.json lacks {', '.join(missing)}: not a run made by impjax train")
  for key in ("num_envs", "env_steps", "eval_every", "eval_envs", "seed"):
    if saved.get(key) is not None:
      RUN_CHECKS[key].check(f"config.json {key}", saved[key])


def run(args: argparse.Namespace) -> int:
  from impjax.methods import get_method

  out = args.out or os.path.join("runs", f"{args.task}-{args.method}-s{args.seed}")
  # Everything is checked before a folder is made or JAX starts.
  try:
    v.check_args(args, RUN_CHECKS, skip_none=UNSET)
    if os.path.exists(out) and not os.path.isdir(out):
      raise ValueError(f"--out {out} is a file, not a folder")
  except ValueError as e:
    return _error(str(e))
  if args.resume:
    from impjax import checkpoint

    try:
      saved = checkpoint.read_config(out)
    except (FileNotFoundError, ValueError) as e:
      return _error(str(e))
    run_cfg = saved
    if args.env_steps is not None:
      if args.env_steps < saved.get("env_steps", 0):
        return _error(
          f"--env-steps {args.env_steps} is below the run's {saved['env_steps']}; "
          "a resumed run can only be extended"
        )
      run_cfg = {**saved, "env_steps": args.env_steps}
    if checkpoint.latest_step(out) is None:
      return _error(f"{out} has no checkpoint to resume from")
    try:
      _saved_settings(run_cfg)
      _, sac = build_configs({"env_overrides": {}, "sac_overrides": {}, **run_cfg})
    except ValueError as e:
      return _error(f"{out}/config.json: {e}")
  else:
    try:
      get_method(args.method)
      env_overrides = parse_overrides(args.env, "env")
      if args.beta is not None:
        env_overrides["beta"] = args.beta
      if args.gamma is not None:
        env_overrides["gamma"] = args.gamma
      sac_overrides = parse_overrides(args.sac, "SAC")
      run_cfg = dict(
        task=args.task,
        method=args.method,
        preset=args.preset,
        num_envs=args.num_envs,
        seed=args.seed,
        env_steps=DEFAULTS["env_steps"] if args.env_steps is None else args.env_steps,
        eval_every=args.eval_every,
        eval_every_steps=args.eval_every_steps,
        eval_envs=args.eval_envs,
        env_overrides=env_overrides,
        sac_overrides=sac_overrides,
      )
      _, sac = build_configs(run_cfg)
    except ValueError as e:
      return _error(str(e))
    if os.path.exists(os.path.join(out, "config.json")):
      return _error(f"{out} already holds a run: pass --resume to continue it, or another --out")
  import jax

  if args.distributed:
    jax.distributed.initialize()
  try:
    check_devices(run_cfg["num_envs"], sac, jax.device_count())
  except ValueError as e:
    return _error(str(e))
  if args.resume and args.env_steps is not None:
    checkpoint.write_config(out, run_cfg)
  try:
    return _train(
      run_cfg,
      out,
      resume=args.resume,
      progress=not args.no_progress,
      stop_at_success=args.stop_at_success,
      time_limit_s=args.time_limit,
    )
  except ValueError as e:
    return _error(str(e))


def _train(
  run_cfg: dict,
  out: str,
  *,
  resume: bool,
  progress: bool,
  stop_at_success: float | None = None,
  time_limit_s: float | None = None,
) -> int:
  import jax
  from tqdm import tqdm

  import envs_mjx
  import impjax
  from impjax import checkpoint
  from impjax.agents import config as sac_config
  from impjax.agents import train as sac_train
  from impjax.metrics import reaches_target
  from impjax.startup import StartupTimer

  startup = StartupTimer(impjax.START_TIME)
  if resume and checkpoint.latest_step(out) is None:
    return _error(f"{out} has no checkpoint to resume from")
  startup.enter("build")
  env = envs_mjx.make(run_cfg["task"], method=run_cfg["method"], **run_cfg["env_overrides"])
  _, sac = build_configs(run_cfg)
  if not resume:
    if run_cfg["preset"] == "auto":  # the run folder records what it resolved to
      run_cfg = {**run_cfg, "preset": sac_config.auto_preset()}
    run_cfg = {**run_cfg, "sac": dataclasses.asdict(sac), "device": str(jax.devices()[0])}
    checkpoint.write_config(out, run_cfg)
  num_envs = run_cfg["num_envs"]
  # Eval cadence: --eval-every (epochs) wins, else --eval-every-steps, else the preset's.
  eval_every = run_cfg.get("eval_every") or sac.epochs_for(
    run_cfg.get("eval_every_steps") or sac.eval_every_env_steps, num_envs
  )
  horizon = env.config.horizon
  eval_fn = sac_train.make_eval_fn(
    env,
    sac,
    num_envs=run_cfg["eval_envs"],
    num_control_steps=horizon + max(env.config.primitives.max_calls),
    seed=run_cfg["seed"] + 10_000,
  )

  total = run_cfg["env_steps"]
  # Wall-clock across resumes: `training/walltime` restarts with each process, so the log also
  # gets `training/walltime_total`, continued from the checkpointed epoch's record (set when
  # the checkpoint is restored: a damaged latest one falls back to the one before).
  resumed = {"walltime_offset": 0.0}
  logger = LazyRunLogger(out)
  bar = tqdm(total=total, unit="step", disable=not progress, dynamic_ncols=True, smoothing=0.1)
  last = {"steps": 0}
  t_start = time.time()

  best = BestEval()

  def status_fn(phase: str) -> None:
    if not startup.enter(phase):
      return
    if phase != "training":
      bar.set_description(startup.label(phase))
      if not progress:
        print(f"[{time.time() - t_start:7.1f}s] {startup.label(phase)}", flush=True)
      return
    bar.set_description("training")
    info = startup.breakdown()
    with open(os.path.join(out, "startup.json"), "w") as f:
      json.dump(info, f, indent=1)
    tqdm.write(startup.describe(), file=sys.stdout)

  def progress_fn(env_steps: int, metrics: dict) -> None:
    if "eval/episode_success" in metrics:
      best.update(metrics["eval/episode_success"])
    metrics = {
      **metrics,
      "training/walltime_total": resumed["walltime_offset"] + metrics.get("training/walltime", 0.0),
    }
    logger.log(env_steps, metrics)
    bar.update(env_steps - last["steps"])
    last["steps"] = env_steps
    post = {
      "sps": f"{metrics.get('training/sps', float('nan')):.0f}",
      "reward": f"{metrics.get('training/primitive_reward', float('nan')):.2f}",
    }
    if "eval/episode_success" in metrics:
      last["eval"] = metrics["eval/episode_success"]
    if "eval" in last:
      post["eval_success"] = f"{last['eval']:.2f}"
    bar.set_postfix(post)
    if not progress:
      print(
        f"[{time.time() - t_start:7.1f}s] steps {env_steps}/{total} "
        + " ".join(f"{k}={v}" for k, v in post.items()),
        flush=True,
      )

  def params_fn(epoch: int, env_steps: int, params) -> None:
    checkpoint.save_tree(out, "params", epoch, params)
    if best.take_improvement():
      checkpoint.save_tree(out, "best", epoch, params, keep=1)

  def state_fn(epoch: int, env_steps: int, state) -> None:
    checkpoint.save_tree(out, "checkpoints", epoch, {"state": state, "env_steps": env_steps})

  def restore_fn(like):
    epoch, tree = checkpoint.restore_latest(
      out, "checkpoints", {"state": like, "env_steps": 0}, on_skip=checkpoint.warn_skipped
    )
    logged = supersede_rows(out, epoch)
    resumed["walltime_offset"] = walltime_at(logged, epoch)
    best.best = best_success(logged)
    return tree["state"], int(tree["env_steps"])

  try:
    _, params, metrics = sac_train.train(
      env,
      sac,
      num_envs=num_envs,
      seed=run_cfg["seed"],
      num_env_steps=total,
      progress_fn=progress_fn,
      eval_fn=eval_fn,
      eval_every=eval_every,
      checkpoint_fn=params_fn,
      checkpoint_every=eval_every,
      state_checkpoint_fn=state_fn,
      restore_state_fn=restore_fn if resume else None,
      time_limit_s=time_limit_s,
      status_fn=status_fn,
      stop_fn=(
        (lambda m: reaches_target(m["eval/episode_success"], stop_at_success))
        if stop_at_success is not None
        else None
      ),
    )
  except checkpoint.CheckpointReadError as e:
    bar.close()
    logger.close()
    return _error(f"cannot resume: {e}")
  except OSError as e:  # a full disk, while checkpointing or logging
    bar.close()
    with contextlib.suppress(OSError):
      logger.close()
    kept = checkpoint.latest_step(out)
    print(
      f"impjax train: stopped: {e}. "
      + (
        f"The checkpoints up to epoch {kept} are intact: free some space, then continue with "
        f"impjax train --out {out} --resume"
        if kept is not None
        else "No checkpoint was written yet."
      ),
      file=sys.stderr,
    )
    return 1
  except sac_train.NonFiniteLossError as e:
    bar.close()
    with contextlib.suppress(OSError):
      checkpoint.save_tree(out, "params", e.epoch, e.params)
    logger.close()
    print(
      f"impjax train: stopped: {e}. Saved the last good parameters to {out}/params/{e.epoch}. "
      "Lower the learning rates (--sac policy_learning_rate=...) or the reward scale.",
      file=sys.stderr,
    )
    return 1
  except KeyboardInterrupt:
    bar.close()
    logger.close()
    print(f"\ninterrupted; continue with: impjax train --out {out} --resume", file=sys.stderr)
    return 130
  bar.close()
  logger.close()
  success = metrics.get("eval/episode_success", math.nan)
  if metrics.get("training/stopped_early"):
    why = (
      f"eval success reached {stop_at_success}"
      if stop_at_success is not None and reaches_target(success, stop_at_success)
      else f"time limit {time_limit_s} s"
    )
    print(f"stopped early: {why}")
  print(
    f"done: {metrics.get('training/env_steps', total)} env steps in "
    f"{time.time() - t_start:.0f} s; final eval success {success:.2f}; run folder {out}"
  )
  return 0

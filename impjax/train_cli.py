"""``impjax train``: train IMP-HRL, MAPLE or an ablation on a task, with logs and checkpoints.

Bare ``impjax train`` runs the small CPU default (Door, IMP-HRL, 32 envs, stop at 90 % eval
success) that the README's first command uses. Everything lands in the run folder (``--out``):
config.json, metrics.jsonl, TensorBoard logs (tb/), full-state checkpoints at every eval
(checkpoints/) and agent parameters (params/). ``--resume`` continues an interrupted run from
its last checkpoint.
"""

from __future__ import annotations

import argparse
import os

from impjax import validation as v
from impjax.cli_args import as_flag, given_options, parse_overrides
from impjax.train_run import (  # noqa: F401
  _error,
  build_configs,
  check_devices,
  init_source,
  train_run,
)
from impjax.validation import frozen

# The old private name of `train_run` (impjax.suite called it).
_train = train_run

# The README's main command: Door (it learns on every seed within minutes on 2 cores), the
# device's preset (`cpu` on a CPU), stop at 90 % eval success or after 200k env steps.
DEFAULTS = dict(
  task="door",
  method="imp-hrl",
  preset="auto",
  num_envs=32,
  stop_at_success=0.9,
  # Fresh evals that must confirm a curve eval at the target before the run stops (the suite's
  # 3 x 32): the first 32-episode eval to read >= 90 % is often a lucky draw.
  stop_confirm_evals=3,
)


# A new run's budget when --env-steps is not given: room past where each task was measured to
# learn on the CPU (docs/results.md; the stop rule ends a run sooner). Door's seeds reached 90 % at
# 25-55k env steps, Lift's at 66-178k; Wipe's default IMP-HRL seed 0 stopped at 834k (MAPLE 270k).
# Cleanup has not been learnt in any budget measured; 1M is a budget, not a promise.
TASK_ENV_STEPS = {"door": 200_000, "lift": 400_000, "wipe": 1_000_000, "cleanup": 1_000_000}
DEFAULT_ENV_STEPS = 200_000  # a task not in the table (the toy env of the tests)


def env_steps_budget(task: str, given: int | None) -> int:
  """--env-steps if given, else the task's budget (`TASK_ENV_STEPS`)."""
  return given if given is not None else TASK_ENV_STEPS.get(task, DEFAULT_ENV_STEPS)


# The options that define a run as config.json fields of the same name (a resumed run keeps
# its own); --env, --sac, --beta and --gamma are compared with its recorded overrides.
RUN_SETTINGS = (
  "task", "method", "preset", "num_envs", "seed", "eval_every", "eval_every_steps", "eval_envs",
)  # fmt: skip


def add_arguments(p: argparse.ArgumentParser) -> None:
  p.add_argument("--task", default=DEFAULTS["task"], help="lift | door | wipe | cleanup")
  p.add_argument(
    "--method", default=DEFAULTS["method"], help="imp-hrl | maple | case1 | case2 | case3"
  )
  p.add_argument(
    "--preset",
    default=DEFAULTS["preset"],
    help="SAC preset: auto (cpu on a CPU, else fast) | cpu | fast | paper | massive "
    "(thousands of envs on a GPU)",
  )
  p.add_argument("--num-envs", type=int, default=DEFAULTS["num_envs"])
  p.add_argument("--seed", type=int, default=0)
  p.add_argument(
    "--env-steps",
    type=int,
    default=None,
    help="low-level control steps over all envs, prefill included (default: the task's, "
    + ", ".join(f"{t} {n:,}" for t, n in TASK_ENV_STEPS.items())
    + "; with --resume: extend the run to this many)",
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
  add_init_arguments(p)
  p.add_argument(
    "--keep-params-every-steps",
    type=int,
    default=None,
    metavar="ENV_STEPS",
    help="also keep the policy saved first past every multiple of ENV_STEPS in OUT/snapshots/ "
    "(params/ keeps the last two): `impjax eval OUT --epoch E` evaluates any of them",
  )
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
  add_stop_arguments(p)
  p.add_argument(
    "--time-limit", type=float, default=None, metavar="SECONDS", help="stop after this wall-clock"
  )
  p.add_argument("--no-progress", action="store_true", help="plain log lines, no progress bar")
  p.add_argument(
    "--profile",
    default=None,
    metavar="DIR",
    help="write a jax.profiler trace of 2 epochs after the first to DIR/trace and the epoch's "
    "time breakdown (device, host, eval, rollout and update chunks alone, recompiles) to "
    "DIR/profile.json (impjax.agents.profile); blocks on every epoch",
  )
  p.add_argument(
    "--profile-trace-epochs",
    type=int,
    default=2,
    metavar="N",
    help="with --profile: epochs in the trace (default 2; 0: no trace). On a CPU an MJX "
    "task's trace records every op of the physics loops: keep it 0 there (tens of GB)",
  )
  p.add_argument(
    "--distributed",
    action="store_true",
    help="multi-host: call jax.distributed.initialize() first (reads JAX_COORDINATOR_ADDRESS, "
    "JAX_NUM_PROCESSES, JAX_PROCESS_ID)",
  )


def add_init_arguments(p: argparse.ArgumentParser) -> None:
  """The warm-start flags: a source run and one of its epochs."""
  p.add_argument(
    "--init-from",
    default=None,
    metavar="RUN",
    help="start a new run from the policy, critics and temperatures of the run folder RUN "
    "(same task and method; fresh optimiser states, replay and env-step count), e.g. with "
    "other --env/--sac settings. Not a resume: the critics refit to a replay that holds only "
    "the new run's transitions, and a learnt policy loses success at first unless --sac "
    "prefill_env_steps fills it with a few thousand of them first (--resume keeps the replay)",
  )
  p.add_argument(
    "--init-epoch",
    type=int,
    default=None,
    metavar="E",
    help="with --init-from: that run's parameters of epoch E (params/ or snapshots/; "
    "default its latest)",
  )


def add_stop_arguments(p: argparse.ArgumentParser) -> None:
  """The early-stop flags: a success target, its patience and its confirmation."""
  p.add_argument(
    "--stop-at-success",
    type=float,
    default=DEFAULTS["stop_at_success"],
    metavar="FRACTION",
    help="stop once an eval's success rate reaches FRACTION and --stop-confirm-evals fresh "
    f"evals agree (default {DEFAULTS['stop_at_success']})",
  )
  p.add_argument(
    "--stop-patience",
    type=int,
    default=1,
    metavar="N",
    help="stop only once N curve evals in a row reach --stop-at-success (default 1; the count "
    "starts again with --resume)",
  )
  p.add_argument(
    "--stop-confirm-evals",
    type=int,
    default=DEFAULTS["stop_confirm_evals"],
    metavar="N",
    help="when a curve eval reaches --stop-at-success, run N more evals of --eval-envs fresh "
    "episodes each and stop only if their pooled success reaches it too (default "
    f"{DEFAULTS['stop_confirm_evals']}; 0: the curve eval decides, and a few dozen episodes are "
    "often a lucky draw)",
  )
  p.add_argument(
    "--no-stop-at-success",
    dest="stop_at_success",
    action="store_const",
    const=None,
    help="train the whole --env-steps budget whatever the eval success",
  )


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
  "stop_patience": v.POSITIVE_INT,
  "stop_confirm_evals": v.NON_NEGATIVE_INT,
  # 0 is valid: stop after the first epoch (startup benchmarks use it).
  "time_limit": v.NON_NEGATIVE,
  "keep_params_every_steps": v.POSITIVE_INT,
  "init_epoch": v.NON_NEGATIVE_INT,
}
UNSET = (
  "env_steps",
  "eval_every",
  "eval_every_steps",
  "beta",
  "gamma",
  "stop_at_success",
  "time_limit",
  "keep_params_every_steps",
  "init_epoch",
)


def _saved_settings(saved: dict) -> None:
  """A resumed run's config.json must still describe a valid run (it may have been edited)."""
  missing = [k for k in ("task", "method", "preset", "num_envs", "env_steps") if k not in saved]
  if missing:
    raise ValueError(f"config.json lacks {', '.join(missing)}: not a run made by impjax train")
  for key in ("num_envs", "env_steps", "eval_every", "eval_envs", "seed"):
    if saved.get(key) is not None:
      RUN_CHECKS[key].check(f"config.json {key}", saved[key])


def resume_conflicts(args: argparse.Namespace, saved: dict) -> list[str]:
  """The run settings given on a `--resume` command line that differ from the run's config.json
  (`saved`), as 'FLAG VALUE (the run's: VALUE)'; those that agree (`--task lift` naming the
  folder) are fine. Without this check they would be ignored silently."""
  conflicts = [
    f"{as_flag(key)} {getattr(args, key)} (the run's: {saved.get(key)})"
    for key in given_options(args, add_arguments, RUN_SETTINGS)
    if getattr(args, key) != saved.get(key)
  ]
  env = parse_overrides(args.env, "env")
  env.update({k: getattr(args, k) for k in ("beta", "gamma") if getattr(args, k) is not None})
  for what, given, recorded in (
    ("--env", env, saved.get("env_overrides") or {}),
    ("--sac", parse_overrides(args.sac, "SAC"), saved.get("sac_overrides") or {}),
  ):
    for k, value in given.items():
      if k not in recorded or frozen(recorded[k]) != frozen(value):
        conflicts.append(f"{what} {k}={value} (the run's: {recorded.get(k, 'its default')})")
  return conflicts


def _init_flags(args: argparse.Namespace) -> tuple[str | None, int | None]:
  """(--init-from, --init-epoch), refused where they cannot mean anything."""
  init_from, init_epoch = getattr(args, "init_from", None), getattr(args, "init_epoch", None)
  if init_from is not None and args.resume:
    raise ValueError(
      "--init-from starts a new run from another run's parameters, --resume continues the "
      "run in --out from its own checkpoint: give one of them"
    )
  if init_epoch is not None and init_from is None:
    raise ValueError("--init-epoch picks an epoch of --init-from's run: give --init-from")
  return init_from, init_epoch


def run(args: argparse.Namespace) -> int:
  from impjax.methods import get_method

  out = args.out or os.path.join("runs", f"{args.task}-{args.method}-s{args.seed}")
  # Everything is checked before a folder is made or JAX starts.
  try:
    v.check_args(args, RUN_CHECKS, skip_none=UNSET)
    if os.path.exists(out) and not os.path.isdir(out):
      raise ValueError(f"--out {out} is a file, not a folder")
    init_from, init_epoch = _init_flags(args)
  except ValueError as e:
    return _error(str(e))
  if args.resume:
    from impjax import checkpoint

    try:
      saved = checkpoint.read_config(out)
      conflicts = resume_conflicts(args, saved)
    except (FileNotFoundError, ValueError) as e:
      return _error(str(e))
    if conflicts:
      return _error(
        f"{out} was trained with other settings: {'; '.join(conflicts)}. A resumed run keeps "
        "its config.json (--env-steps extends it); to train other settings, start a new run "
        "with another --out"
      )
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
        env_steps=env_steps_budget(args.task, args.env_steps),
        eval_every=args.eval_every,
        eval_every_steps=args.eval_every_steps,
        eval_envs=args.eval_envs,
        env_overrides=env_overrides,
        sac_overrides=sac_overrides,
      )
      _, sac = build_configs(run_cfg)
      if init_from is not None:
        run_cfg["init_from"] = init_source(init_from, init_epoch, run_cfg)
    except (ValueError, FileNotFoundError) as e:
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
    return train_run(
      run_cfg,
      out,
      resume=args.resume,
      progress=not args.no_progress,
      stop_at_success=args.stop_at_success,
      stop_patience=args.stop_patience,
      stop_confirm_evals=args.stop_confirm_evals,
      time_limit_s=args.time_limit,
      profile_dir=getattr(args, "profile", None),
      profile_trace_epochs=getattr(args, "profile_trace_epochs", 2),
      keep_params_every_steps=getattr(args, "keep_params_every_steps", None),
    )
  except ValueError as e:
    return _error(str(e))

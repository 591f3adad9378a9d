"""``impjax reproduce``: train every (task, method) over several seeds; write the paper's
success table and its figures (forces, compositionality, learning curves, stiffness profiles).

``impjax reproduce --tasks lift,door,wipe,cleanup --methods imp-hrl,maple --seeds 5`` trains
each (task, method) for seeds ``0..4`` (all seeds at once on one device through `train`'s
replicas; ``--seed-batch K`` trains K at a time to save memory), then evaluates every final
policy deterministically on ``--success-episodes`` (20, as the paper) and
``--force-episodes`` (500) freshly randomised episodes, and records one traced episode (the
stiffness and running primitive at every control step) of the first seed.
``impjax reproduce --ablation --task wipe`` runs appendix A (case1..3 vs imp-hrl).

Run folder (``--out``): ``results/<task>-<method>.json`` (everything measured; an existing one
is reused unless ``--force``; one saved right after training, marked ``"final_eval":
"pending"``, is finished from the saved params without retraining, so a run cut off during its
final evaluation keeps its curves), ``params/<task>-<method>/`` (final params, leading seed axis)
and the report: ``success_table.{md,json}``, ``max_force.{png,json}``,
``compositionality.{png,json}``, ``learning_curves.{png,json}`` (eval return; ``success_curves.png``
the eval success rate beside it), ``stiffness_profiles.png``
(and ``ablation.{png,md,json}``). ``--report-only`` redraws the report from ``results/``.

Derived numbers all come from :mod:`impjax.metrics`: success mean ± std over seeds; max force
mean ± std over the successful episodes of all seeds (`max_force_stats`); compositionality per
seed over its first ``--comp-runs`` (30) successful episodes (`compositionality`; NaN for a seed
without success), mean ± std over seeds; learning curves: each seed's eval return normalised
to [0, 1] with the (task, method)'s min and max over all seeds (`normalize_curve`), mean ± std
over seeds (`mean_std_over_seeds`), convergence time (`convergence_time`) of the mean curve in
env steps and wall-clock seconds.
"""

from __future__ import annotations

import argparse
import dataclasses
import glob
import json
import math
import os
import sys
import time
from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import numpy as np

from impjax import validation as v

PAPER_TASKS = ("lift", "door", "wipe", "cleanup")
ABLATION_METHODS = ("case1", "case2", "case3", "imp-hrl")
ROW_LABELS = {
  "maple": "MAPLE (Simulation)",
  "imp-hrl": "Ours (Simulation)",
  "case1": "Case 1: + adaptive controller",
  "case2": "Case 2: + affordance coupling",
  "case3": "Case 3: stiffness action only",
}
NOT_RUN = "not run"
# The paper's simulated success rates (its Table "Success Rates", 20 runs each).
PAPER_SIM_SUCCESS = {
  "maple": {"lift": 1.0, "door": 1.0, "wipe": 0.42, "cleanup": 0.91},
  "imp-hrl": {"lift": 1.0, "door": 1.0, "wipe": 0.86, "cleanup": 0.87},
}
# IMP-HRL's: the time-to-success targets (the GPU issue).
PAPER_SUCCESS = PAPER_SIM_SUCCESS["imp-hrl"]


def add_arguments(p: argparse.ArgumentParser) -> None:
  p.add_argument("--tasks", default=",".join(PAPER_TASKS), help="comma-separated tasks")
  p.add_argument("--methods", default="imp-hrl,maple", help="comma-separated methods")
  p.add_argument("--seeds", type=int, default=5, help="number of seeds (0..N-1 + offset)")
  p.add_argument("--seed-offset", type=int, default=0)
  p.add_argument("--seed-batch", type=int, default=0, help="seeds trained at once (0: all of them)")
  p.add_argument("--ablation", action="store_true", help="appendix A: case1..3 vs imp-hrl")
  p.add_argument("--task", default="wipe", help="the ablation's task")
  p.add_argument("--preset", default="fast", help="SAC preset: fast | paper")
  p.add_argument("--num-envs", type=int, default=64, help="envs per seed")
  p.add_argument(
    "--env-steps", type=int, default=500_000, help="low-level steps per seed, prefill included"
  )
  p.add_argument(
    "--eval-every",
    type=int,
    default=None,
    help="epochs between curve points (default: the preset's eval_every_env_steps)",
  )
  p.add_argument("--curve-episodes", type=int, default=20, help="episodes per curve point")
  p.add_argument("--success-episodes", type=int, default=20, help="final success episodes")
  p.add_argument("--force-episodes", type=int, default=500, help="final force/sketch episodes")
  p.add_argument("--comp-runs", type=int, default=30, help="successful runs per seed for f_comp")
  p.add_argument("--env", action="append", default=[], metavar="KEY=VALUE", help="env override")
  p.add_argument("--sac", action="append", default=[], metavar="KEY=VALUE", help="SAC override")
  p.add_argument(
    "--time-limit", type=float, default=None, help="training wall-clock seconds per (task, method)"
  )
  p.add_argument(
    "--stop-at-success",
    action="store_true",
    help="stop training once every seed's curve eval reaches the target success rate",
  )
  p.add_argument(
    "--success-target",
    type=float,
    default=None,
    help="target success fraction for time-to-success (default: the paper's rate per task)",
  )
  p.add_argument("--out", default=None, help="run folder (default runs/reproduce[-ablation])")
  p.add_argument("--force", action="store_true", help="retrain results that already exist")
  p.add_argument("--report-only", action="store_true", help="redraw the report from results/")
  p.add_argument("--no-progress", action="store_true", help="no per-epoch log lines")
  p.add_argument(
    "--suite",
    default=None,
    metavar="NAME",
    help="run the learning regression suite NAME (cpu | gpu; impjax.suite) instead: resumable, "
    "one run folder per task/method/seed under --out (default runs/suite-NAME)",
  )
  p.add_argument("--suite-only", default=None, metavar="PREFIX", help="suite runs named PREFIX*")
  p.add_argument(
    "--export", default=None, metavar="DIR", help="suite: copy each finished run's record to DIR"
  )
  p.add_argument(
    "--jobs",
    type=int,
    default=1,
    metavar="N",
    help="suite: train up to N runs at once, each in its own process (log: OUT/RUN.log)",
  )


def _error(msg: str) -> int:
  print(f"impjax reproduce: error: {msg}", file=sys.stderr)
  return 2


# The options a learning suite (`--suite`) takes; the others it fixes itself (impjax.suite), and
# the suite-only ones mean nothing without it.
SUITE_OPTIONS = ("suite", "suite_only", "export", "jobs", "out", "no_progress", "env", "sac")
SUITE_ONLY_OPTIONS = ("suite_only", "export", "jobs")


def misplaced_options(args: argparse.Namespace) -> list[str]:
  """The options given away from their defaults that do not apply: with `--suite`, those the
  suite fixes; without it, the suite-only ones. As flags (`--num-envs`), in parser order."""
  from impjax.cli_args import as_flag, given_options

  if args.suite is None:
    names = SUITE_ONLY_OPTIONS
  else:
    names = [k for k in vars(args) if k not in SUITE_OPTIONS]
  return [as_flag(k) for k in given_options(args, add_arguments, names)]


def _split(text: str) -> list[str]:
  return [t.strip() for t in text.split(",") if t.strip()]


def resolve_tasks(
  requested: Sequence[str], available: Sequence[str]
) -> tuple[list[str], list[str]]:
  """(tasks to run, tasks skipped because not registered yet); unknown names raise."""
  unknown = [t for t in requested if t not in PAPER_TASKS]
  if unknown:
    raise ValueError(f"unknown task(s) {', '.join(unknown)}; the paper's: {', '.join(PAPER_TASKS)}")
  run = [t for t in requested if t in available]
  return run, [t for t in requested if t not in available]


# What each flag allows; flags in UNSET are None when not given.
RUN_CHECKS: dict[str, v.Kind] = {
  "seeds": v.POSITIVE_INT,
  "seed_offset": v.SEED,
  "seed_batch": v.NON_NEGATIVE_INT,
  "num_envs": v.POSITIVE_INT,
  "env_steps": v.POSITIVE_INT,
  "eval_every": v.POSITIVE_INT,
  "curve_episodes": v.POSITIVE_INT,
  "success_episodes": v.POSITIVE_INT,
  "force_episodes": v.POSITIVE_INT,
  "comp_runs": v.POSITIVE_INT,
  "time_limit": v.NON_NEGATIVE,
  "success_target": v.PROBABILITY,
}
UNSET = ("time_limit", "success_target", "eval_every")


class _UsageError(ValueError):
  """Bad reproduce arguments: `run` prints the message as `impjax reproduce: error: ...`."""


class _Plan(NamedTuple):
  """What a checked `impjax reproduce` command line trains."""

  tasks: list[str]
  skipped: list[str]
  methods: list[str]
  env_overrides: dict
  sac_overrides: dict
  sac: Any
  seeds: list[int]


def run(args: argparse.Namespace) -> int:
  misplaced = misplaced_options(args)
  if misplaced and args.suite is not None:
    return _error(
      f"not taken with --suite: {', '.join(misplaced)} (a suite fixes its tasks, methods, "
      "seeds, sizes and budgets, impjax.suite); pick runs with --suite-only, make a variant "
      "with --env/--sac"
    )
  if misplaced:
    return _error(f"taken only with --suite NAME: {', '.join(misplaced)}")
  if args.suite is not None:
    from impjax import suite
    from impjax.cli_args import parse_overrides

    if args.suite not in suite.SUITES:
      return _error(f"unknown suite {args.suite!r}; valid suites: {', '.join(suite.SUITES)}")
    try:
      return suite.run_suite(
        args.suite,
        args.out,
        args.export,
        args.suite_only,
        progress=not args.no_progress,
        jobs=args.jobs,
        env_overrides=parse_overrides(args.env, "env"),
        sac_overrides=parse_overrides(args.sac, "SAC"),
      )
    except ValueError as e:
      return _error(str(e))
  out = args.out or os.path.join("runs", "reproduce-ablation" if args.ablation else "reproduce")
  if args.report_only:
    results = load_results(out)
    if not results:
      return _error(f"{out}/results holds no results yet")
    paths = write_report(results, out, ablation=args.ablation)
    print(f"wrote {len(paths)} report files to {out}")
    return 0
  try:
    plan = check_plan(args)
  except _UsageError as e:
    return _error(str(e))
  return reproduce(args, out, plan)


def check_plan(args: argparse.Namespace) -> _Plan:
  """The tasks, methods, configs and seeds of ``args``, checked before anything trains; bad
  input raises `_UsageError`. Prints a line for each requested task that is not registered."""
  import envs_mjx
  from impjax.agents import config as sac_config
  from impjax.cli_args import parse_overrides
  from impjax.methods import get_method
  from impjax.train_cli import check_devices

  try:
    if args.seeds < 1:  # the older message, kept
      raise ValueError("--seeds must be at least 1")
    v.check_args(args, RUN_CHECKS, skip_none=UNSET)
    if args.seed_offset + args.seeds - 1 > v.MAX_SEED:
      raise ValueError(f"--seed-offset + --seeds must stay below {v.MAX_SEED}")
    requested = [args.task] if args.ablation else _split(args.tasks)
    methods = list(ABLATION_METHODS) if args.ablation else _split(args.methods)
    for m in methods:
      get_method(m)
    env_overrides = parse_overrides(args.env, "env")
    sac_overrides = parse_overrides(args.sac, "SAC")
    tasks, skipped = resolve_tasks(requested, envs_mjx.names())
  except ValueError as e:
    raise _UsageError(str(e)) from None
  for t in skipped:
    print(
      f"impjax reproduce: skipping task {t!r}: not registered yet "
      f"(available: {', '.join(envs_mjx.names())})",
      file=sys.stderr,
    )
  if not tasks:
    raise _UsageError("none of the requested tasks is available")

  try:  # before any training: a bad --env would otherwise end the run with a traceback
    if "method" in env_overrides:
      raise ValueError("method=... is not an env option here: use --methods")
    for task in tasks:
      for method in methods:
        envs_mjx.default_config(task, method=method, **env_overrides)
  except (ValueError, TypeError) as e:
    raise _UsageError(f"--env: {e}") from None
  try:
    sac = sac_config.get_config(args.preset, **sac_overrides)
  except (ValueError, TypeError) as e:
    raise _UsageError(f"--sac: {e}") from None
  import jax

  try:
    check_devices(args.num_envs, sac, jax.device_count())
  except ValueError as e:
    raise _UsageError(str(e)) from None
  seeds = [args.seed_offset + i for i in range(args.seeds)]
  return _Plan(tasks, skipped, methods, env_overrides, sac_overrides, sac, seeds)


def reproduce(args: argparse.Namespace, out: str, plan: _Plan) -> int:
  """Trains and evaluates every (task, method) of ``plan`` not already in ``out/results``,
  then writes the report."""
  run_info = dict(
    preset=args.preset,
    env_overrides=plan.env_overrides,
    sac_overrides=plan.sac_overrides,
    sac=dataclasses.asdict(plan.sac),
  )
  t_start = time.time()
  for task in plan.tasks:
    for method in plan.methods:
      _reproduce_one(args, out, plan, task, method, run_info, t_start)
  results = load_results(out)
  paths = write_report(results, out, ablation=args.ablation, skipped=plan.skipped)
  print(
    f"done in {time.time() - t_start:.0f} s; report: " + ", ".join(sorted(paths)) + f" in {out}"
  )
  return 0


def _reproduce_one(
  args: argparse.Namespace,
  out: str,
  plan: _Plan,
  task: str,
  method: str,
  run_info: dict,
  t_start: float,
) -> None:
  """One (task, method): reuse its result, finish a pending final evaluation, or train it."""
  import envs_mjx

  sac, seeds, env_overrides = plan.sac, plan.seeds, plan.env_overrides
  path = result_path(out, task, method)
  params_dir = os.path.join(out, "params", f"{task}-{method}")
  existing = None
  if os.path.exists(path) and not args.force:
    with open(path) as f:
      existing = json.load(f)
    if existing.get("final_eval") != "pending":
      print(f"{task}/{method}: reusing {path} (--force retrains)")
      return
  env = envs_mjx.make(task, method=method, **env_overrides)
  final_kw = dict(
    num_control_steps=env.episode_control_steps,
    success_episodes=args.success_episodes,
    force_episodes=args.force_episodes,
    comp_runs=args.comp_runs,
  )
  if existing is not None:  # trained earlier, cut off before or during its final eval
    print(f"{task}/{method}: trained earlier; final evaluation from {params_dir}")
    params = load_seed_params(params_dir, env, sac, len(existing["seeds"]))
    result = final_evaluation(env, sac, existing, params, **final_kw)
    save_result(out, result)
    s = np.asarray(result["success"]["per_seed"])
    print(f"{task}/{method}: success {100 * s.mean():.1f} ± {100 * s.std():.1f} %")
    return
  print(f"{task}/{method}: training seeds {seeds} ({args.env_steps} env steps each)")

  def progress(env_steps: int, metrics: dict, task=task, method=method) -> None:
    if args.no_progress or "eval/episode_return" not in metrics:
      return
    r = np.asarray(metrics["eval/episode_return"])
    s = np.asarray(metrics["eval/episode_success"])
    print(
      f"  [{time.time() - t_start:7.0f}s] {task}/{method} steps {env_steps}: "
      f"eval return {r.mean():.2f} (seeds {np.round(r, 2).tolist()}), "
      f"success {np.round(100 * s, 1).tolist()} %, "
      f"primitive reward {np.mean(metrics['training/primitive_reward']):.2f}",
      flush=True,
    )

  result = run_experiment(
    env,
    sac,
    task=task,
    method=method,
    seeds=seeds,
    num_envs=args.num_envs,
    num_env_steps=args.env_steps,
    eval_every=args.eval_every,
    curve_episodes=args.curve_episodes,
    **final_kw,
    seed_batch=args.seed_batch or None,
    control_dt=env.config.control_dt,
    progress_fn=progress,
    success_target=(
      args.success_target if args.success_target is not None else PAPER_SUCCESS.get(task, 1.0)
    ),
    stop_at_success=args.stop_at_success,
    time_limit_s=args.time_limit,
    params_dir=params_dir,
    on_trained=lambda trained: save_result(out, {**trained, "run": run_info}),
  )
  save_result(out, {**result, "run": run_info})
  s = np.asarray(result["success"]["per_seed"])
  print(f"{task}/{method}: success {100 * s.mean():.1f} ± {100 * s.std():.1f} %")


# ---- training and evaluation ---------------------------------------------------------------


def replica(tree: Any, g: int) -> Any:
  """The ``g``-th seed's slice of a pytree with a leading seed axis."""
  import jax

  return jax.tree.map(lambda x: x[g], tree)


def _train_seed_batch(
  env: Any,
  sac: Any,
  chunk: Sequence[int],
  curve_eval: Callable,
  *,
  eval_seed: int,
  progress_fn: Callable[[int, dict], None] | None,
  success_target: float,
  stop_at_success: bool,
  **train_kwargs: Any,
) -> tuple[Any, dict, tuple[list, list, list, list]]:
  """Trains the seeds ``chunk`` at once (replicas) with a curve eval every ``eval_every``
  epochs; returns (params, metrics, (curve env steps, walltime, returns, successes))."""
  from impjax import metrics as metrics_lib
  from impjax.agents import acting
  from impjax.agents import train as sac_train

  steps_c, wall_c, ret_c, succ_c = [], [], [], []
  eval_fn = acting.make_replica_eval_fn(curve_eval, num_replicas=len(chunk), seed=eval_seed)

  def progress(steps, metrics, steps_c=steps_c, wall_c=wall_c, ret_c=ret_c, succ_c=succ_c):
    if "eval/episode_return" in metrics:
      steps_c.append(int(steps))
      wall_c.append(float(metrics["training/walltime"]))
      ret_c.append(np.asarray(metrics["eval/episode_return"], float))
      succ_c.append(np.asarray(metrics["eval/episode_success"], float))
    if progress_fn is not None:
      progress_fn(steps, metrics)

  _, params, metrics = sac_train.train(
    env,
    sac,
    **train_kwargs,
    eval_fn=eval_fn,
    progress_fn=progress,
    replica_seeds=chunk,
    stop_fn=(
      (
        lambda m: all(
          metrics_lib.reaches_target(v, success_target) for v in np.ravel(m["eval/episode_success"])
        )
      )
      if stop_at_success
      else None
    ),
  )
  return params, metrics, (steps_c, wall_c, ret_c, succ_c)


def _trained_record(
  *,
  task: str,
  method: str,
  seeds: list[int],
  num_envs: int,
  env_steps: int,
  wall: float,
  control_dt: float | None,
  env: Any,
  curve: tuple[list, list, list, list],
  curve_episodes: int,
  success_target: float,
) -> dict[str, Any]:
  """`run_experiment`'s result after training, the final evaluation still pending."""
  from impjax import metrics as metrics_lib

  curve_steps, walltime, returns, successes = curve
  names = list(getattr(env, "primitive_names", [f"p{i}" for i in range(env.num_primitives)]))
  tts = [
    metrics_lib.first_reaching(curve_steps, wall, succ, success_target)
    for wall, succ in zip(walltime, successes, strict=True)
  ]
  return {
    "task": task,
    "method": method,
    "seeds": seeds,
    "num_envs": num_envs,
    "env_steps": env_steps,
    "wall_s": wall,
    "control_dt": control_dt,
    "primitive_names": names,
    "atomic_ids": [i for i, n in enumerate(names) if n == "atomic"],
    "curve": {
      "env_steps": curve_steps,
      "walltime": walltime,
      "episode_return": returns,
      "episode_success": successes,
      "episodes": curve_episodes,
    },
    "time_to_success": {
      "target": success_target,
      "env_steps": [t[0] for t in tts],
      "walltime": [t[1] for t in tts],
    },
    **pending_final_eval(seeds, control_dt),
  }


def _train_seeds(
  env: Any,
  sac: Any,
  seeds: list[int],
  curve_eval: Callable,
  *,
  seed_batch: int | None,
  params_dir: str | None,
  eval_seed: int,
  progress_fn: Callable[[int, dict], None] | None,
  success_target: float,
  stop_at_success: bool,
  **train_kwargs: Any,
) -> tuple[Any, int, float, tuple[list, list, list, list]]:
  """Trains ``seeds``, ``seed_batch`` at a time, and saves the params under ``params_dir``;
  returns (params with a leading seed axis, env steps, wall-clock, (curve env steps, per-seed
  walltime, returns, successes))."""
  import jax

  batch = seed_batch or len(seeds)
  curve_steps: list[int] = []
  walltime: list[list[float]] = []
  returns: list[list[float]] = []
  successes: list[list[float]] = []
  all_params = []
  t0 = time.time()
  env_steps = 0
  for start in range(0, len(seeds), batch):
    chunk = seeds[start : start + batch]
    params, metrics, (steps_c, wall_c, ret_c, succ_c) = _train_seed_batch(
      env,
      sac,
      chunk,
      curve_eval,
      eval_seed=eval_seed,
      progress_fn=progress_fn,
      success_target=success_target,
      stop_at_success=stop_at_success,
      **train_kwargs,
    )
    env_steps = int(metrics.get("training/env_steps", 0))
    curve_steps = steps_c
    for g in range(len(chunk)):
      walltime.append(wall_c)
      returns.append([float(r[g]) for r in ret_c])
      successes.append([float(s[g]) for s in succ_c])
    all_params.append(params)
  wall = time.time() - t0
  params = jax.tree.map(lambda *xs: np.concatenate(xs), *all_params)
  if params_dir is not None:
    from impjax import checkpoint

    checkpoint.save_tree(os.path.dirname(params_dir), os.path.basename(params_dir), 0, params)
  return params, env_steps, wall, (curve_steps, walltime, returns, successes)


def run_experiment(
  env: Any,
  sac: Any,
  *,
  task: str,
  method: str,
  seeds: Sequence[int],
  num_envs: int,
  num_control_steps: int,
  num_env_steps: int | None = None,
  num_epochs: int | None = None,
  eval_every: int | None = None,
  curve_episodes: int = 20,
  success_episodes: int = 20,
  force_episodes: int = 500,
  comp_runs: int = 30,
  seed_batch: int | None = None,
  eval_seed: int = 2025,
  control_dt: float | None = None,
  progress_fn: Callable[[int, dict], None] | None = None,
  params_dir: str | None = None,
  success_target: float = 1.0,
  stop_at_success: bool = False,
  time_limit_s: float | None = None,
  on_trained: Callable[[dict[str, Any]], None] | None = None,
) -> dict[str, Any]:
  """Trains one (task, method) over ``seeds`` and evaluates it; returns a JSON-able dict.

  Keys: ``task``, ``method``, ``seeds``, ``primitive_names``, ``atomic_ids``, ``env_steps``,
  ``wall_s``; ``curve`` (``env_steps`` [E]; per seed ``walltime``, ``episode_return``,
  ``episode_success`` [S][E]: the deterministic eval every ``eval_every`` epochs on
  ``curve_episodes`` episodes); ``success`` (``per_seed`` fractions over
  ``success_episodes``); ``force`` (per seed ``max_contact_force`` and ``success`` of the
  ``force_episodes`` episodes); ``mean_stiffness`` (per seed, the episodes' mean stiffness
  per axis averaged over those episodes; zeros for envs without stiffness); ``sequences``
  (per seed the primitive-id sequences of its first ``comp_runs`` successful episodes);
  ``samples`` (5 sample runs of the first seed as names,
  successful ones first); ``stiffness_profile`` (one traced episode of the first seed);
  ``time_to_success`` (per seed the env steps and wall-clock of the first curve eval whose
  success reaches ``success_target``, None if none did). ``stop_at_success`` ends training once
  every seed of a batch has reached it; ``time_limit_s`` bounds each batch's training time.
  ``on_trained(result)`` receives the result once training is done and the params are saved,
  before the final evaluation (its keys are `pending_final_eval`'s placeholders), so a run cut
  off during the final evaluation keeps its curves (``impjax reproduce`` saves it).
  """

  from impjax.agents import acting
  from impjax.agents import train as sac_train

  seeds = [int(s) for s in seeds]
  networks = sac_train.make_networks(env, sac)
  curve_eval = acting.make_evaluator(
    env, networks, num_envs=curve_episodes, num_control_steps=num_control_steps
  )

  params, env_steps, wall, curve = _train_seeds(
    env,
    sac,
    seeds,
    curve_eval,
    seed_batch=seed_batch,
    params_dir=params_dir,
    eval_seed=eval_seed,
    progress_fn=progress_fn,
    success_target=success_target,
    stop_at_success=stop_at_success,
    num_envs=num_envs,
    num_env_steps=num_env_steps,
    num_epochs=num_epochs,
    eval_every=eval_every,
    time_limit_s=time_limit_s,
  )

  trained = _trained_record(
    task=task,
    method=method,
    seeds=seeds,
    num_envs=num_envs,
    env_steps=env_steps,
    wall=wall,
    control_dt=control_dt,
    env=env,
    curve=curve,
    curve_episodes=curve_episodes,
    success_target=success_target,
  )
  if on_trained is not None:
    on_trained(trained)
  return final_evaluation(
    env,
    sac,
    trained,
    params,
    num_control_steps=num_control_steps,
    success_episodes=success_episodes,
    force_episodes=force_episodes,
    comp_runs=comp_runs,
    eval_seed=eval_seed,
    evaluators={curve_episodes: curve_eval},
  )


def pending_final_eval(seeds: Sequence[int], control_dt: float | None) -> dict[str, Any]:
  """Placeholders of the final-evaluation keys: a trained but not yet evaluated result.

  The report shows such a result's curves and time-to-success, and "n/a" for success, force,
  compositionality and stiffness; ``impjax reproduce`` on the same folder runs the missing
  final evaluation from the saved params instead of retraining.
  """
  n = len(seeds)
  return {
    "final_eval": "pending",
    "success": {"per_seed": [math.nan] * n, "episodes": 0},
    "force": {"max_contact_force": [[]] * n, "success": [[]] * n, "episodes": 0},
    "mean_stiffness": [[math.nan]] * n,
    "sequences": [[]] * n,
    "comp_runs": 0,
    "samples": [],
    "samples_successful": 0,
    "stiffness_profile": {
      "seed": int(seeds[0]),
      "stiffness": [],
      "primitive": [],
      "success": False,
      "control_dt": control_dt,
    },
  }


def final_evaluation(
  env: Any,
  sac: Any,
  result: dict[str, Any],
  params: Any,
  *,
  num_control_steps: int,
  success_episodes: int = 20,
  force_episodes: int = 500,
  comp_runs: int = 30,
  eval_seed: int = 2025,
  evaluators: dict[int, Callable] | None = None,
) -> dict[str, Any]:
  """``result`` (a trained one, see `pending_final_eval`) with its final evaluation filled in.

  ``params`` has a leading seed axis. Deterministic policies on ``success_episodes`` and
  ``force_episodes`` freshly randomised episodes per seed, and one traced episode of the
  first seed; the same keys give the same episodes whether or not training ran in this process.
  """
  import jax

  from impjax import metrics as metrics_lib
  from impjax.agents import acting
  from impjax.agents import train as sac_train

  networks = sac_train.make_networks(env, sac)
  evaluators = dict(evaluators or {})

  def make(n: int, trace: bool = False) -> Callable:
    if not trace and n in evaluators:
      return evaluators[n]
    fn = acting.make_evaluator(
      env, networks, num_envs=n, num_control_steps=num_control_steps, record_trace=trace
    )
    if not trace:
      evaluators[n] = fn
    return fn

  names = result["primitive_names"]
  seeds = result["seeds"]
  # The force episodes also record the traces (one compile fewer than a separate 1-episode
  # trace evaluator); the stiffness profile is the first seed's first force episode.
  success_eval, force_eval = make(success_episodes), make(force_episodes, trace=True)
  # Three keys as before the merge (the third was the trace's): earlier results stay comparable.
  key_success, key_force = jax.random.split(jax.random.PRNGKey(eval_seed + 1), 3)[:2]
  success_per_seed, forces, force_success, sequences, stiffness = [], [], [], [], []
  samples: list[list[str]] = []
  for g in range(len(seeds)):
    policy = replica(params.policy, g)
    s = jax.device_get(success_eval(policy, key_success))
    success_per_seed.append(float(np.mean(np.asarray(s["success"]) > 0.5)))
    f = jax.device_get(force_eval(policy, key_force))
    ok = np.asarray(f["success"]) > 0.5
    forces.append([float(x) for x in f["max_contact_force"]])
    stiffness.append(np.mean(np.asarray(f["mean_stiffness"], float), axis=0).tolist())
    force_success.append([bool(x) for x in ok])
    seqs = [[int(p) for p in row if p >= 0] for row in np.asarray(f["primitive_sequence"])]
    # Sketches cut at each episode's first success, as MAPLE scores compositionality.
    sketches = metrics_lib.success_sketches(f["primitive_sequence"], ok, f["calls_to_success"])
    sequences.append(sketches[:comp_runs])
    if g == 0:
      order = [i for i in range(len(seqs)) if ok[i]] + [i for i in range(len(seqs)) if not ok[i]]
      samples = [[names[p] for p in seqs[i]] for i in order[:5]]
      t = f
  length = int(t["episode_length"][0])
  prim = [int(p) for p in np.asarray(t["primitive_trace"][0])[:length]]
  profile = {
    "seed": seeds[0],
    "stiffness": np.asarray(t["stiffness_trace"][0])[:length].tolist(),
    "primitive": [names[p] if p >= 0 else "none" for p in prim],
    "success": bool(t["success"][0] > 0.5),
    "control_dt": result.get("control_dt"),
  }
  return {
    **result,
    "final_eval": "done",
    "success": {"per_seed": success_per_seed, "episodes": success_episodes},
    "force": {"max_contact_force": forces, "success": force_success, "episodes": force_episodes},
    "mean_stiffness": stiffness,
    "sequences": sequences,
    "comp_runs": comp_runs,
    "samples": samples,
    "samples_successful": int(sum(force_success[0][:])) if force_success else 0,
    "stiffness_profile": profile,
  }


def load_seed_params(params_dir: str, env: Any, sac: Any, num_seeds: int) -> Any:
  """The final params `run_experiment` saved in ``params_dir`` (leading seed axis)."""
  import jax

  from impjax import checkpoint
  from impjax.agents import train as sac_train

  networks = sac_train.make_networks(env, sac)
  keys = jax.random.split(jax.random.PRNGKey(0), num_seeds)
  like = jax.vmap(lambda k: sac_train.init_learner(networks, sac, k).agent_params())(keys)
  run_dir, kind = os.path.dirname(params_dir), os.path.basename(params_dir)
  return checkpoint.restore_tree(run_dir, kind, 0, like)


def result_path(out: str, task: str, method: str) -> str:
  return os.path.join(out, "results", f"{task}-{method}.json")


def save_result(out: str, result: dict[str, Any]) -> str:
  path = result_path(out, result["task"], result["method"])
  os.makedirs(os.path.dirname(path), exist_ok=True)
  from impjax import checkpoint  # here, not at the top: JAX stays out of the CLI's start-up

  checkpoint.write_json(path, result, allow_nan=True)  # a crash never leaves half a result
  return path


def load_results(out: str) -> list[dict[str, Any]]:
  results = []
  for path in sorted(glob.glob(os.path.join(out, "results", "*.json"))):
    with open(path) as f:
      results.append(json.load(f))
  return results


# ---- derived numbers (all through impjax.metrics) ------------------------------------------


def summarize(result: dict[str, Any]) -> dict[str, Any]:
  """The numbers the report shows for one (task, method), computed with `impjax.metrics`."""
  from impjax import metrics

  success = np.asarray(result["success"]["per_seed"], float)
  forces = np.asarray(result["force"]["max_contact_force"], float)
  ok = np.asarray(result["force"]["success"], bool)
  force = metrics.max_force_stats(forces.reshape(-1), ok.reshape(-1))
  comp = [
    metrics.compositionality(seqs, result["atomic_ids"]) if seqs else math.nan
    for seqs in result["sequences"]
  ]
  comp_arr = np.asarray(comp, float)
  with np.errstate(invalid="ignore"):
    comp_mean = float(np.nanmean(comp_arr)) if np.isfinite(comp_arr).any() else math.nan
    comp_std = float(np.nanstd(comp_arr)) if np.isfinite(comp_arr).any() else math.nan

  curve = result["curve"]
  steps = np.asarray(curve["env_steps"], float)
  raw = np.asarray(curve["episode_return"], float)
  learning: dict[str, Any] = {"env_steps": steps.tolist()}
  if steps.size:
    lo, hi = float(np.nanmin(raw)), float(np.nanmax(raw))
    norm = np.stack([metrics.normalize_curve(r, lo, hi) for r in raw])
    _, mean, std = metrics.mean_std_over_seeds(norm)
    wall = np.mean(np.asarray(curve["walltime"], float), axis=0)
    conv = metrics.convergence_time(steps, mean)
    conv_wall = metrics.convergence_time(wall, mean)
    # Success beside the return: on Wipe the return fell while success rose (a policy that
    # swaps one-step atomic calls for long push strokes earns fewer per-call rewards).
    succ = np.asarray(curve["episode_success"], float)
    _, succ_mean, succ_std = metrics.mean_std_over_seeds(succ)
    learning.update(
      walltime=wall.tolist(),
      mean=mean.tolist(),
      std=std.tolist(),
      success_mean=succ_mean.tolist(),
      success_std=succ_std.tolist(),
      normalization={"lo": lo, "hi": hi},
      convergence={
        "index": conv.index,
        "env_steps": conv.step,
        "wall_s": conv_wall.step,
        "plateau": conv.plateau,
      },
    )
  return {
    "success_mean": float(100 * success.mean()),
    "success_std": float(100 * success.std()),
    "success_per_seed": (100 * success).tolist(),
    "success_episodes": result["success"]["episodes"],
    "force_mean": force.mean,
    "force_std": force.std,
    "force_count": force.count,
    "force_episodes": result["force"]["episodes"],
    "mean_stiffness": np.mean(np.asarray(result["mean_stiffness"], float), axis=0).tolist(),
    "compositionality_mean": comp_mean,
    "compositionality_std": comp_std,
    "compositionality_per_seed": comp,
    "learning": learning,
  }


# ---- report ---------------------------------------------------------------------------------


def _cell(mean: float, std: float, digits: int = 1) -> str:
  if not math.isfinite(mean):
    return "n/a"
  return f"{mean:.{digits}f} ± {std:.{digits}f}" if math.isfinite(std) else f"{mean:.{digits}f}"


def _nan_to_none(x: Any) -> Any:
  if isinstance(x, float) and not math.isfinite(x):
    return None
  if isinstance(x, dict):
    return {k: _nan_to_none(v) for k, v in x.items()}
  if isinstance(x, list):
    return [_nan_to_none(v) for v in x]
  return x


def _dump(path: str, obj: Any) -> None:
  with open(path, "w") as f:
    json.dump(_nan_to_none(obj), f, indent=2)  # strict JSON: NaN -> null


def success_table(
  results: Sequence[dict[str, Any]], tasks: Sequence[str], methods: Sequence[str]
) -> tuple[str, dict[str, Any]]:
  """The paper's success table: a row per method, a column per task, % mean ± std over seeds."""
  by = {(r["task"], r["method"]): summarize(r) for r in results}
  head = "| | " + " | ".join(t.capitalize() for t in tasks) + " |"
  lines = [head, "|---|" + "---|" * len(tasks)]
  cells: dict[str, dict[str, Any]] = {}
  for m in methods:
    row, cells[m] = [], {}
    for t in tasks:
      s = by.get((t, m))
      if s is None:
        row.append(NOT_RUN)
        cells[m][t] = None
        continue
      row.append(_cell(s["success_mean"], s["success_std"]))
      cells[m][t] = {
        "mean": s["success_mean"],
        "std": s["success_std"],
        "per_seed": s["success_per_seed"],
        "episodes": s["success_episodes"],
        "seeds": len(s["success_per_seed"]),
      }
    lines.append(f"| {ROW_LABELS.get(m, m)} | " + " | ".join(row) + " |")
  table = "\n".join(lines) + "\n"
  data = {
    "layout": "rows: methods, columns: tasks; success rate (%) mean ± std over seeds",
    "tasks": list(tasks),
    "methods": list(methods),
    "cells": cells,
  }
  return table, data


@dataclasses.dataclass
class _Report:
  """What every section of `write_report` reads: the results by (task, method), the row and
  column order, and `path(name)`, which records each file written."""

  results: Sequence[dict[str, Any]]
  tasks: list[str]
  methods: list[str]
  summaries: dict[tuple[str, str], dict[str, Any]]
  res: dict[tuple[str, str], dict[str, Any]]
  keys: list[tuple[str, str]]
  out: str
  paths: dict[str, str]

  def path(self, name: str) -> str:
    self.paths[name] = os.path.join(self.out, name)
    return self.paths[name]

  def per_task(self, fn: Callable[[str, str], Any]) -> dict[str, dict[str, Any]]:
    """``{task: {method: fn(task, method)}}`` over the (task, method) pairs with results."""
    return {t: {m: fn(t, m) for m in self.methods if (t, m) in self.res} for t in self.tasks}


def write_report(
  results: Sequence[dict[str, Any]],
  out: str,
  *,
  ablation: bool = False,
  skipped: Sequence[str] = (),
) -> dict[str, str]:
  """Writes the tables and figures for ``results`` into ``out``; returns name -> path."""
  os.makedirs(out, exist_ok=True)
  tasks = [t for t in PAPER_TASKS if any(r["task"] == t for r in results)]
  tasks += sorted({r["task"] for r in results} - set(tasks))  # e.g. the toy env in tests
  order = list(ABLATION_METHODS) if ablation else ["maple", "imp-hrl", "case1", "case2", "case3"]
  methods = [m for m in order if any(r["method"] == m for r in results)]
  methods += sorted({r["method"] for r in results} - set(methods))
  columns = tasks + [t for t in skipped if t not in tasks]
  summaries = {(r["task"], r["method"]): summarize(r) for r in results}
  res = {(r["task"], r["method"]): r for r in results}
  keys = [(t, m) for t in tasks for m in methods if (t, m) in res]
  rp = _Report(results, tasks, methods, summaries, res, keys, out, paths={})
  _report_success(rp, columns)
  _report_time_to_success(rp)
  f_mean, f_std = _report_forces(rp)
  _report_compositionality(rp)
  _report_curves(rp)
  _report_stiffness(rp)
  if ablation:
    _report_ablation(rp, f_mean, f_std)
  return rp.paths


def _report_success(rp: _Report, columns: list[str]) -> None:
  """Success table (Markdown + JSON)."""
  results, methods, path = rp.results, rp.methods, rp.path
  table, data = success_table(results, columns, methods)
  with open(path("success_table.md"), "w") as f:
    f.write("# Success rates (%), simulation\n\n")
    f.write(table)
    f.write(
      "\nDeterministic policy, freshly randomised episodes; mean ± std over seeds. "
      f"'{NOT_RUN}': task not trained in this run.\n"
    )
  _dump(path("success_table.json"), data)


def _report_time_to_success(rp: _Report) -> None:
  """Time-to-success: env steps and wall-clock to the target success rate, per seed."""
  results, path = rp.results, rp.path
  tts_rows = [r for r in results if "time_to_success" in r]
  if tts_rows:
    lines = [
      "| task | method | target | seeds reached | env steps (mean) | wall-clock s (mean) |",
      "|---|---|---|---|---|---|",
    ]
    tts_data: dict[str, Any] = {}
    for r in tts_rows:
      t = r["time_to_success"]
      hit = [i for i, x in enumerate(t["env_steps"]) if x is not None]
      steps = [t["env_steps"][i] for i in hit]
      wall = [t["walltime"][i] for i in hit]
      lines.append(
        f"| {r['task']} | {r['method']} | {100 * t['target']:.0f} % | {len(hit)}/{len(r['seeds'])}"
        f" | {np.mean(steps):,.0f} | {np.mean(wall):.0f} |"
        if hit
        else f"| {r['task']} | {r['method']} | {100 * t['target']:.0f} % | 0/{len(r['seeds'])}"
        f" | not reached in {r['env_steps']:,} | not reached in {r['wall_s']:.0f} |"
      )
      tts_data.setdefault(r["task"], {})[r["method"]] = {**t, "seeds": r["seeds"]}
    with open(path("time_to_success.md"), "w") as f:
      f.write("# Time to the target success rate (curve evals)\n\n" + "\n".join(lines) + "\n")
      f.write(
        "\nFirst deterministic curve eval whose success reaches the target; wall-clock since "
        "the start of training (compilation, prefill and evals included).\n"
      )
    _dump(path("time_to_success.json"), tts_data)


def _report_forces(rp: _Report) -> tuple[dict, dict]:
  """Max interaction force: mean ± std over successful episodes (all seeds)."""
  from impjax import plots

  summaries, path = rp.summaries, rp.path
  f_mean = rp.per_task(lambda t, m: summaries[(t, m)]["force_mean"])
  f_std = rp.per_task(lambda t, m: summaries[(t, m)]["force_std"])
  plots.grouped_bars(
    f_mean,
    f_std,
    path=path("max_force.png"),
    ylabel="max interaction force (N)",
    title="Max interaction force over successful episodes",
  )
  _dump(
    path("max_force.json"),
    rp.per_task(
      lambda t, m: {
        "mean": summaries[(t, m)]["force_mean"],
        "std": summaries[(t, m)]["force_std"],
        "successful_episodes": summaries[(t, m)]["force_count"],
        "episodes_per_seed": summaries[(t, m)]["force_episodes"],
        "mean_stiffness": summaries[(t, m)]["mean_stiffness"],
      }
    ),
  )
  return f_mean, f_std


def _report_compositionality(rp: _Report) -> None:
  """Compositionality + 5 sample sequences per (task, method)."""
  from impjax import plots

  summaries, res, keys, path = rp.summaries, rp.res, rp.keys, rp.path
  names = list(dict.fromkeys(n for k in keys for n in res[k]["primitive_names"]))
  plots.sequence_rows(
    {f"{t} / {m}": res[(t, m)]["samples"] for t, m in keys},
    path=path("compositionality.png"),
    primitive_names=names,
    scores={f"{t} / {m}": summaries[(t, m)]["compositionality_mean"] for t, m in keys},
  )
  _dump(
    path("compositionality.json"),
    rp.per_task(
      lambda t, m: {
        "mean": summaries[(t, m)]["compositionality_mean"],
        "std": summaries[(t, m)]["compositionality_std"],
        "per_seed": summaries[(t, m)]["compositionality_per_seed"],
        "runs_per_seed": [len(s) for s in res[(t, m)]["sequences"]],
        "samples": res[(t, m)]["samples"],
      }
    ),
  )


def _report_curves(rp: _Report) -> None:
  """Learning curves with the convergence point, and the same evals' success rate."""
  from impjax import plots

  summaries, res, keys, path = rp.summaries, rp.res, rp.keys, rp.path
  panels: dict[str, dict[str, dict]] = {}
  success_panels: dict[str, dict[str, dict]] = {}
  for t, m in keys:
    lr = summaries[(t, m)]["learning"]
    if "mean" not in lr:
      continue
    c = lr["convergence"]
    label = None
    if math.isfinite(c["env_steps"]):
      label = f"{c['env_steps']:.3g} steps, {c['wall_s']:.0f} s"
    panels.setdefault(t, {})[m] = {
      "x": lr["env_steps"],
      "mean": lr["mean"],
      "std": lr["std"],
      "converged_x": c["env_steps"],
      "converged_label": label,
    }
    success_panels.setdefault(t, {})[m] = {
      "x": lr["env_steps"],
      "mean": lr["success_mean"],
      "std": lr["success_std"],
      "target": res[(t, m)].get("time_to_success", {}).get("target"),
    }
  if panels:
    plots.learning_curves(panels, path=path("learning_curves.png"))
    plots.learning_curves(
      success_panels, path=path("success_curves.png"), ylabel="eval success rate"
    )
  _dump(path("learning_curves.json"), rp.per_task(lambda t, m: summaries[(t, m)]["learning"]))


def _report_stiffness(rp: _Report) -> None:
  """Stiffness profiles of one traced episode each."""
  from impjax import plots

  res, keys, path = rp.res, rp.keys, rp.path
  profiles = {
    f"{t} / {m} (seed {res[(t, m)]['stiffness_profile']['seed']})": {
      "stiffness": res[(t, m)]["stiffness_profile"]["stiffness"],
      "primitive": res[(t, m)]["stiffness_profile"]["primitive"],
      "primitive_names": res[(t, m)]["primitive_names"],
    }
    for t, m in keys
    if res[(t, m)]["stiffness_profile"]["primitive"]
  }
  if profiles:
    dts = {res[k]["stiffness_profile"].get("control_dt") for k in keys}
    plots.stiffness_profiles(
      profiles, path=path("stiffness_profiles.png"), control_dt=dts.pop() if len(dts) == 1 else None
    )


def _report_ablation(rp: _Report, f_mean: dict, f_std: dict) -> None:
  """Ablation (appendix A): convergence and forces per method, one panel per task."""
  from impjax import plots

  tasks, methods, summaries, path = rp.tasks, rp.methods, rp.summaries, rp.path
  for t in tasks:
    conv = {
      m: summaries[(t, m)]["learning"].get("convergence", {}).get("env_steps", math.nan)
      for m in methods
      if (t, m) in summaries
    }
    plots.ablation_panels(
      conv, f_mean[t], f_std[t], path=path("ablation.png"), title=f"Ablation on {t}"
    )
    lines = [
      f"# Ablation (appendix A) on {t}",
      "",
      "| | success (%) | convergence (env steps) | convergence (s) | max force (N) |",
      "|---|---|---|---|---|",
    ]
    rows = {}
    for m in conv:
      s = summaries[(t, m)]
      c = s["learning"].get("convergence", {})
      rows[m] = {
        "success_mean": s["success_mean"],
        "success_std": s["success_std"],
        "convergence_env_steps": c.get("env_steps", math.nan),
        "convergence_wall_s": c.get("wall_s", math.nan),
        "force_mean": s["force_mean"],
        "force_std": s["force_std"],
      }
      r = rows[m]
      lines.append(
        f"| {ROW_LABELS.get(m, m)} | {_cell(r['success_mean'], r['success_std'])} | "
        f"{r['convergence_env_steps']:.3g} | {r['convergence_wall_s']:.0f} | "
        f"{_cell(r['force_mean'], r['force_std'])} |"
      )
    with open(path("ablation.md"), "w") as f:
      f.write("\n".join(lines) + "\n")
    _dump(path("ablation.json"), {"task": t, "methods": rows})

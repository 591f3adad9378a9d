"""``impjax sweep``: a beta/gamma grid of the adaptive stiffness law, every point trained at once.

All grid points train together on one device: `train(..., replica_info={"beta": [G],
"gamma": [G]})` vmaps G independent agents (own policy, optimisers, replay, envs; the envs'
``info["beta"]``/``info["gamma"]`` set per point) inside the usual `pmap`. Every point uses the
same seed (common random numbers), so differences between points come from the gains alone, and
point g equals a single ``impjax train --beta B --gamma C`` run with that seed.

Outputs in the run folder (``--out``): ``sweep.json`` (grid, per-point final eval and training
summaries, eval curves, the run settings including the SAC config), ``sweep.md`` (tables over
beta x gamma), ``heatmap_success.png``, ``heatmap_max_force.png`` and the final parameters
(``params/<epoch>``, leading grid axis, point order as in ``sweep.json``).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import sys
import time
from collections.abc import Callable, Sequence
from typing import Any

from impjax import validation as v

DEFAULTS = dict(
  task="wipe",
  method="imp-hrl",
  preset="fast",
  beta="0.5,1,2,4",
  gamma="0.01,0.1,1",
  num_envs=32,
  env_steps=60_000,
)


def parse_grid(text: str, what: str) -> list[float]:
  """``"0.5,1,2"`` -> ``[0.5, 1.0, 2.0]``; empty, repeated or non-finite values raise."""
  try:
    values = [float(v) for v in text.split(",") if v.strip()]
  except ValueError:
    raise ValueError(f"--{what} {text!r} is not a comma-separated list of numbers") from None
  if not values:
    raise ValueError(f"--{what} is empty")
  if any(not math.isfinite(v) for v in values) or len(set(values)) != len(values):
    raise ValueError(f"--{what} {text!r} must hold distinct finite numbers")
  return values


def grid_points(betas: Sequence[float], gammas: Sequence[float]) -> list[tuple[float, float]]:
  """The grid in replica order: beta-major, ``(betas[i], gammas[j])`` is point ``i * G_g + j``."""
  return [(b, g) for b in betas for g in gammas]


def add_arguments(p: argparse.ArgumentParser) -> None:
  p.add_argument("--task", default=DEFAULTS["task"], help="lift | door | wipe | cleanup")
  p.add_argument("--method", default=DEFAULTS["method"], help="an adaptive method: imp-hrl | case1")
  p.add_argument("--beta", default=DEFAULTS["beta"], help="comma-separated beta values")
  p.add_argument("--gamma", default=DEFAULTS["gamma"], help="comma-separated gamma values")
  p.add_argument(
    "--relative",
    action="store_true",
    help="beta/gamma values are multiples of the task's configured gains",
  )
  p.add_argument("--preset", default=DEFAULTS["preset"], help="SAC preset: fast | paper")
  p.add_argument("--num-envs", type=int, default=DEFAULTS["num_envs"], help="envs per grid point")
  p.add_argument(
    "--env-steps",
    type=int,
    default=DEFAULTS["env_steps"],
    help="low-level control steps per grid point, prefill included",
  )
  p.add_argument("--seed", type=int, default=0, help="the seed of every grid point")
  p.add_argument(
    "--eval-every",
    type=int,
    default=None,
    help="epochs between evals (default: the preset's eval_every_env_steps)",
  )
  p.add_argument("--eval-envs", type=int, default=32, help="episodes per eval and grid point")
  p.add_argument("--out", default=None, help="run folder (default runs/sweep-TASK-METHOD-sSEED)")
  p.add_argument(
    "--env", action="append", default=[], metavar="KEY=VALUE", help="env override (repeatable)"
  )
  p.add_argument(
    "--sac",
    action="append",
    default=[],
    metavar="KEY=VALUE",
    help="SAC override (repeatable); replay memory is per grid point, e.g. "
    "--sac replay_capacity=200000",
  )
  p.add_argument("--no-progress", action="store_true", help="no per-epoch log lines")


def _error(msg: str) -> int:
  print(f"impjax sweep: error: {msg}", file=sys.stderr)
  return 2


# What each flag allows (the same words as impjax train's).
RUN_CHECKS: dict[str, v.Kind] = {
  "num_envs": v.POSITIVE_INT,
  "env_steps": v.POSITIVE_INT,
  "seed": v.SEED,
  "eval_every": v.POSITIVE_INT,
  "eval_envs": v.POSITIVE_INT,
}


def _setup(args: argparse.Namespace) -> tuple[Any, Any, list, list, dict, dict, str]:
  """Checks ``args`` and builds the env: (env, sac, betas, gammas, env overrides, SAC
  overrides, out). Bad input raises ValueError (`run` prints it as the verb's error)."""
  from impjax.cli_args import parse_overrides
  from impjax.methods import get_method
  from impjax.train_cli import check_devices

  v.check_args(args, RUN_CHECKS, skip_none=("eval_every",))
  betas = parse_grid(args.beta, "beta")
  gammas = parse_grid(args.gamma, "gamma")
  for what, values in (("beta", betas), ("gamma", gammas)):
    if min(values) < 0:
      raise ValueError(f"--{what} values must be >= 0, got {min(values):g}")
  method = get_method(args.method)
  env_overrides = parse_overrides(args.env, "env")
  sac_overrides = parse_overrides(args.sac, "SAC")
  if not method.adaptive:
    raise ValueError(
      f"method {args.method!r} has no adaptive controller, so beta/gamma change nothing; "
      "sweep imp-hrl or case1"
    )
  if "method" in env_overrides:
    raise ValueError("--env method=... is not an env option here: use --method")
  for key in ("beta", "gamma", "adaptive"):
    if key in env_overrides:
      raise ValueError(f"--env {key}=... conflicts with the sweep; use --beta/--gamma")
  import envs_mjx

  if args.task not in envs_mjx.names():
    raise ValueError(
      f"task {args.task!r} is not registered (available: {', '.join(envs_mjx.names())})"
    )
  out = args.out or os.path.join("runs", f"sweep-{args.task}-{args.method}-s{args.seed}")
  if os.path.exists(os.path.join(out, "sweep.json")):
    raise ValueError(f"{out} already holds a sweep; pass another --out")

  import jax

  from impjax.agents import config as sac_config

  # The configs first: building the env takes seconds.
  envs_mjx.default_config(args.task, method=args.method, **env_overrides)
  sac = sac_config.get_config(args.preset, **sac_overrides)
  check_devices(args.num_envs, sac, jax.device_count())
  env = envs_mjx.make(args.task, method=args.method, **env_overrides)
  ctrl = env.config.controller
  if args.relative:
    betas = [b * ctrl.beta for b in betas]
    gammas = [g * ctrl.gamma for g in gammas]
  elif max(betas) < 0.01 * ctrl.beta:
    print(
      f"impjax sweep: note: beta values are absolute (this task's default is {ctrl.beta:g}, "
      f"gamma {ctrl.gamma:g}); --relative makes them multiples of the defaults",
      file=sys.stderr,
    )
  return env, sac, betas, gammas, env_overrides, sac_overrides, out


def run(args: argparse.Namespace) -> int:
  try:
    env, sac, betas, gammas, env_overrides, sac_overrides, out = _setup(args)
  except ValueError as e:
    return _error(str(e))
  t0 = time.time()

  def progress(env_steps: int, metrics: dict) -> None:
    if args.no_progress:
      return
    line = f"[{time.time() - t0:7.1f}s] steps {env_steps}/{args.env_steps} per point"
    if "eval/episode_success" in metrics:
      s = metrics["eval/episode_success"]
      line += f"  eval success min/mean/max {min(s):.2f}/{sum(s) / len(s):.2f}/{max(s):.2f}"
    print(line, flush=True)

  try:
    result = run_sweep(
      env,
      sac,
      betas=betas,
      gammas=gammas,
      num_envs=args.num_envs,
      num_env_steps=args.env_steps,
      seed=args.seed,
      eval_envs=args.eval_envs,
      eval_every=args.eval_every,
      num_control_steps=env.episode_control_steps,
      progress_fn=progress,
    )
  except ValueError as e:
    return _error(str(e))
  result["run"] = dict(
    task=args.task,
    method=args.method,
    preset=args.preset,
    num_envs=args.num_envs,
    env_steps=args.env_steps,
    seed=args.seed,
    relative=args.relative,
    env_overrides=env_overrides,
    sac_overrides=sac_overrides,
    sac=dataclasses.asdict(sac),
  )
  paths = write_outputs(result, out)
  best = max(result["points"], key=lambda p: p["success"])
  print(
    f"done: {len(result['points'])} grid points in {time.time() - t0:.0f} s; best eval success "
    f"{best['success']:.2f} at beta={best['beta']:g}, gamma={best['gamma']:g}; wrote "
    + ", ".join(os.path.basename(p) for p in paths.values())
    + f" to {out}"
  )
  return 0


def _point_rows(points: list[tuple[float, float]], metrics: dict) -> list[dict[str, float]]:
  """One row per grid point: its (beta, gamma) and final eval / training metrics (NaN where the
  metrics lack a key)."""
  import numpy as np

  def col(key: str) -> list[float]:
    v = metrics.get(key)
    return [math.nan] * len(points) if v is None else [float(x) for x in np.ravel(v)]

  cols = {
    "success": col("eval/episode_success"),
    "max_force_mean": col("eval/max_contact_force_success_mean"),
    "max_force_std": col("eval/max_contact_force_success_std"),
    "max_force_all_mean": col("eval/max_contact_force_mean"),
    "episode_return": col("eval/episode_return"),
    "critic_loss": col("training/critic_loss"),
    "actor_loss": col("training/actor_loss"),
    "nonfinite": col("training/nonfinite"),
  }
  rows = [
    {"beta": float(b), "gamma": float(g), **{k: v[i] for k, v in cols.items()}}
    for i, (b, g) in enumerate(points)
  ]
  return rows


def run_sweep(
  env: Any,
  sac: Any,
  *,
  betas: Sequence[float],
  gammas: Sequence[float],
  num_envs: int,
  num_control_steps: int,
  num_env_steps: int | None = None,
  num_epochs: int | None = None,
  seed: int = 0,
  eval_envs: int = 32,
  eval_every: int | None = None,
  progress_fn: Callable[[int, dict], None] | None = None,
) -> dict[str, Any]:
  """Trains every (beta, gamma) point at once; returns the sweep's results.

  Works with any env whose reset info has scalar ``beta`` and ``gamma`` (the Panda tasks, the
  toy env). Returns a dict with ``betas``, ``gammas``, ``points`` (per grid point, in
  `grid_points` order: final eval ``success``, ``max_force_mean``/``_std`` over successful
  episodes, ``max_force_all_mean``, ``episode_return``, final training losses, ``nonfinite``),
  ``curves`` (eval ``env_steps`` and per point ``success``/``episode_return``), ``wall_s``,
  ``params`` (final `AgentParams` with a leading grid axis; not JSON) and ``metrics`` (the
  final metrics dict of `train`).
  """
  import numpy as np

  from impjax.agents import train as sac_train

  points = grid_points(betas, gammas)
  replica_info = {
    "beta": np.array([b for b, _ in points], np.float32),
    "gamma": np.array([g for _, g in points], np.float32),
  }
  eval_fn = sac_train.make_eval_fn(
    env,
    sac,
    num_envs=eval_envs,
    num_control_steps=num_control_steps,
    seed=seed + 10_000,
    replica_info=replica_info,
  )
  curves: dict[str, list] = {"env_steps": [], "success": [], "episode_return": []}

  def progress(env_steps: int, metrics: dict) -> None:
    if "eval/episode_success" in metrics:
      curves["env_steps"].append(int(env_steps))
      curves["success"].append([float(v) for v in metrics["eval/episode_success"]])
      curves["episode_return"].append([float(v) for v in metrics["eval/episode_return"]])
    if progress_fn is not None:
      progress_fn(env_steps, metrics)

  t0 = time.time()
  _, params, metrics = sac_train.train(
    env,
    sac,
    num_envs=num_envs,
    seed=seed,
    num_epochs=num_epochs,
    num_env_steps=num_env_steps,
    eval_fn=eval_fn,
    eval_every=eval_every,
    progress_fn=progress,
    replica_info=replica_info,
    stop_on_nonfinite=False,  # one diverging point must not end the others
  )
  wall = time.time() - t0

  if not curves["env_steps"]:  # zero epochs: nothing was evaluated
    final = eval_fn(params, 0)
    metrics = {**metrics, **final}
  rows = _point_rows(points, metrics)
  return {
    "betas": [float(b) for b in betas],
    "gammas": [float(g) for g in gammas],
    "grid_order": "beta-major: point i * len(gammas) + j is (betas[i], gammas[j])",
    "points": rows,
    "curves": curves,
    "env_steps": int(metrics.get("training/env_steps", 0)),
    "eval_episodes": eval_envs,
    "wall_s": wall,
    "params": params,
    "metrics": metrics,
  }


def grid_matrix(result: dict[str, Any], key: str) -> list[list[float]]:
  """``key`` of every point as a [len(gammas)][len(betas)] matrix (rows gamma, columns beta)."""
  betas, gammas = result["betas"], result["gammas"]
  by = {(p["beta"], p["gamma"]): p[key] for p in result["points"]}
  return [[by[(b, g)] for b in betas] for g in gammas]


def _fmt(v: float, spec: str = ".2f") -> str:
  return "n/a" if not math.isfinite(v) else format(v, spec)


def markdown_tables(result: dict[str, Any]) -> str:
  """Success (%) and max force (N, mean ± std over successful episodes) over beta x gamma."""
  betas, gammas = result["betas"], result["gammas"]
  run = result.get("run", {})
  head = "| γ \\ β | " + " | ".join(f"{b:g}" for b in betas) + " |"
  rule = "|---|" + "---|" * len(betas)
  lines = [
    f"# β/γ sweep: {run.get('task', '?')} / {run.get('method', '?')}",
    "",
    f"{len(result['points'])} grid points trained at once, {result['env_steps']} env steps "
    f"each, seed {run.get('seed', '?')}, {result['wall_s']:.0f} s wall-clock; final "
    f"deterministic eval on {result['eval_episodes']} episodes per point.",
    "",
    "## Success rate (%)",
    "",
    head,
    rule,
  ]
  succ = grid_matrix(result, "success")
  for g, row in zip(gammas, succ, strict=True):
    lines.append(f"| {g:g} | " + " | ".join(_fmt(100 * v, ".1f") for v in row) + " |")
  lines += ["", "## Max interaction force (N), successful episodes", "", head, rule]
  fm, fs = grid_matrix(result, "max_force_mean"), grid_matrix(result, "max_force_std")
  for g, mrow, srow in zip(gammas, fm, fs, strict=True):
    cells = [
      "n/a" if not math.isfinite(m) else f"{m:.1f} ± {_fmt(s, '.1f')}"
      for m, s in zip(mrow, srow, strict=True)
    ]
    lines.append(f"| {g:g} | " + " | ".join(cells) + " |")
  bad = [p for p in result["points"] if p.get("nonfinite", 0) > 0]
  if bad:
    lines += [
      "",
      "Non-finite losses at: " + ", ".join(f"β={p['beta']:g} γ={p['gamma']:g}" for p in bad),
    ]
  return "\n".join(lines) + "\n"


def write_outputs(result: dict[str, Any], out: str) -> dict[str, str]:
  """Writes sweep.json, sweep.md, the two heatmaps and params/; returns the file paths."""
  from impjax import checkpoint, plots

  os.makedirs(out, exist_ok=True)
  betas = [f"{b:g}" for b in result["betas"]]
  gammas = [f"{g:g}" for g in result["gammas"]]
  paths = {
    "json": os.path.join(out, "sweep.json"),
    "markdown": os.path.join(out, "sweep.md"),
    "heatmap_success": os.path.join(out, "heatmap_success.png"),
    "heatmap_max_force": os.path.join(out, "heatmap_max_force.png"),
  }
  serial = {k: v for k, v in result.items() if k not in ("params", "metrics")}
  with open(paths["json"], "w") as f:
    json.dump(serial, f, indent=2, allow_nan=True)
  with open(paths["markdown"], "w") as f:
    f.write(markdown_tables(result))
  task = result.get("run", {}).get("task", "")
  common = dict(row_labels=gammas, col_labels=betas, row_name="γ", col_name="β")
  plots.heatmap(
    [[100 * v for v in row] for row in grid_matrix(result, "success")],
    path=paths["heatmap_success"],
    title=f"{task} eval success (%)",
    cbar_label="success (%)",
    fmt="{:.0f}",
    **common,
  )
  plots.heatmap(
    grid_matrix(result, "max_force_mean"),
    path=paths["heatmap_max_force"],
    title=f"{task} max interaction force (N), successes",
    cbar_label="force (N)",
    fmt="{:.1f}",
    cmap="magma",
    **common,
  )
  if result.get("params") is not None:
    epoch = int(result.get("metrics", {}).get("training/epoch", 0))
    checkpoint.save_tree(out, "params", epoch, result["params"])
  return paths

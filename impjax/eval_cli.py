"""``impjax eval RUN_DIR``: deterministic evaluation of a trained run.

Prints the success rate, the max interaction force (mean ± std over successful episodes),
compositionality (over successful episodes' primitive sequences) and the mean stiffness, and
writes them to ``RUN_DIR/eval.json``.
"""

from __future__ import annotations

import argparse
import itertools
import math
import os
import sys
import time
from collections.abc import Callable


def format_sequence(names: list[str]) -> str:
  """``grasp -> reach -> atomic x118``: runs of one primitive shown once with their count."""
  parts: list[str] = []
  for name, run in itertools.groupby(names):
    n = len(list(run))
    parts.append(name if n == 1 else f"{name} x{n}")
  return " -> ".join(parts)


def stage_fractions(stages: dict, success) -> tuple[dict[str, float], dict[str, float]]:
  """The fraction of all episodes, and of the failed ones (NaN if none failed), that reached
  each of the env's `task_stages`: where the failures stop on the way to success."""
  import numpy as np

  failed = ~np.asarray(success, bool)
  reached = {k: float(np.mean(v)) for k, v in stages.items()}
  of_failed = {
    k: float(np.mean(np.asarray(v)[failed])) if failed.any() else float("nan")
    for k, v in stages.items()
  }
  return reached, of_failed


def add_arguments(p: argparse.ArgumentParser) -> None:
  p.add_argument("run_dir", help="a run folder made by impjax train")
  p.add_argument("--episodes", type=int, default=100)
  p.add_argument("--seed", type=int, default=12345)
  p.add_argument("--stochastic", action="store_true", help="sample actions instead of argmax/mean")
  p.add_argument("--out", default=None, help="JSON path (default RUN_DIR/eval.json)")
  p.add_argument(
    "--best", action="store_true", help="the parameters of the run's best eval, not the latest"
  )
  p.add_argument(
    "--epoch",
    type=int,
    default=None,
    help="the parameters saved at this epoch (in params/, or snapshots/ of a run trained with "
    "--keep-params-every-steps), not the latest",
  )


def evaluate_run(
  run_dir: str,
  episodes: int,
  seed: int = 12345,
  deterministic: bool = True,
  kind: str = "params",
  epoch: int | None = None,
  log: Callable[[str], None] | None = None,
):
  """Evaluates the run's latest parameters of ``kind`` ('params', or 'best': those of the best
  eval so far; with ``epoch``, those of that epoch in ``kind``); returns a dict of results
  (host floats/lists). ``log`` receives a line as each phase starts (loading, compiling,
  running), so a CPU eval of minutes is not silent."""
  import jax
  import numpy as np

  from impjax import _compile_cache, checkpoint, metrics
  from impjax.agents import acting

  log = log or (lambda line: None)
  log(f"loading {run_dir} ({kind}/)")
  env, networks, params, step, cfg = checkpoint.load_params(run_dir, kind, epoch)
  evaluator = acting.make_evaluator(
    env,
    networks,
    num_envs=episodes,
    num_control_steps=env.episode_control_steps,
    deterministic=deterministic,
  )
  cache = "cache on" if _compile_cache.active_cache_dir() else "cache off"
  size = f"{episodes} episodes x {env.episode_control_steps} control steps"
  log(f"compiling the evaluator: params of epoch {step}, {size} ({cache})")
  key = jax.random.PRNGKey(seed)
  before = _compile_cache.compile_stats()
  compiled = evaluator.lower(params.policy, key).compile()
  log(f"running the episodes ({_compile_cache.compile_stats().since(before).summary()})")
  out = jax.device_get(compiled(params.policy, key))
  success = np.asarray(out["success"]) > 0.5
  forces = metrics.max_force_stats(out["max_contact_force"], success)
  seqs = metrics.success_sketches(out["primitive_sequence"], success, out["calls_to_success"])
  atomic = [i for i, n in enumerate(env.primitive_names) if n == "atomic"]
  names = env.primitive_names
  result = {
    "run_dir": run_dir,
    "params_epoch": step,
    "episodes": episodes,
    "success_rate": float(success.mean()),
    "max_force_mean": float(forces.mean),
    "max_force_std": float(forces.std),
    "compositionality": float(metrics.compositionality(seqs, atomic)) if seqs else float("nan"),
    "mean_episode_return": float(np.mean(out["episode_return"])),
    "mean_primitive_calls": float(np.mean(out["primitive_calls"])),
    "sample_sequences": [[names[i] for i in s] for s in seqs[:5]],
    "sample_failed_sequences": [
      [names[i] for i in s] for s in metrics.failed_sketches(out["primitive_sequence"], success)
    ],
  }
  if cfg.get("init_from"):  # warm-started: its epochs count from the source's parameters
    result["init_from"] = cfg["init_from"]
  result["stages"], result["stages_failed"] = stage_fractions(out["stages"], success)
  if "mean_stiffness" in out:
    result["mean_stiffness"] = [float(v) for v in np.mean(out["mean_stiffness"], axis=0)]
  return result


def run(args: argparse.Namespace) -> int:
  from impjax import checkpoint, metrics, validation

  kind = "best" if args.best else "params"
  try:  # before any env is built or JAX starts
    checks = {
      "episodes": validation.POSITIVE_INT,
      "seed": validation.SEED,
      "epoch": validation.NON_NEGATIVE_INT,
    }
    validation.check_args(args, checks, skip_none=("epoch",))
    if args.best and args.epoch is not None:
      raise ValueError("--best and --epoch each pick the parameters: give one of them")
    if args.epoch is not None and os.path.isdir(args.run_dir):
      kind = checkpoint.epoch_kind(args.run_dir, args.epoch)
    checkpoint.check_run(args.run_dir, kind)
    if args.out is not None and not os.path.isdir(os.path.dirname(os.path.abspath(args.out))):
      raise ValueError(f"--out {args.out}: no folder {os.path.dirname(args.out)}")
  except (FileNotFoundError, ValueError) as e:
    print(f"impjax eval: error: {e}", file=sys.stderr)
    return 2
  t0 = time.time()

  def log(line: str) -> None:  # stderr, as train's phase lines: stdout stays the results
    print(f"[{time.time() - t0:7.1f}s] {line}", file=sys.stderr, flush=True)

  try:
    r = evaluate_run(
      args.run_dir, args.episodes, args.seed, not args.stochastic, kind, args.epoch, log=log
    )
  except (FileNotFoundError, ValueError) as e:
    print(f"impjax eval: error: {e}", file=sys.stderr)
    return 2
  log("done")
  print(f"run {r['run_dir']} (params of epoch {r['params_epoch']}), {r['episodes']} episodes")
  if src := r.get("init_from"):
    steps = f", {src['env_steps']:,} env steps" if src.get("env_steps") is not None else ""
    print(f"  warm-started from   {src['run']} (epoch {src['epoch']}{steps})")
  print(f"  success rate        {100 * r['success_rate']:.1f} %")
  if math.isfinite(r["max_force_mean"]):
    force = f"{r['max_force_mean']:.1f} ± {r['max_force_std']:.1f} N (successes)"
  else:
    force = "n/a (no successful episode)"
  print(f"  max interaction F   {force}")
  print(f"  compositionality    {r['compositionality']:.3f}")
  if "mean_stiffness" in r:
    k = ", ".join(f"{v:.0f}" for v in r["mean_stiffness"])
    print(f"  mean stiffness      [{k}] (Kx, Ky, Kz, Kpsi; 1/s^2)")
  print(f"  mean return         {r['mean_episode_return']:.2f}")
  if r["stages"]:
    names = metrics.most_reached_first(r["stages"])
    reached = ", ".join(f"{k} {100 * r['stages'][k]:.0f} %" for k in names)
    print(f"  stages reached      {reached}")
    if math.isfinite(next(iter(r["stages_failed"].values()))):
      failed = ", ".join(f"{k} {100 * r['stages_failed'][k]:.0f} %" for k in names)
      print(f"    of failed ones    {failed}")
  if r["sample_sequences"]:
    print("  sample primitive sequences:")
  for s in r["sample_sequences"]:
    print("   ", format_sequence(s))
  if r["sample_failed_sequences"]:
    print("  failed episodes (whole, first 5):")
  for s in r["sample_failed_sequences"]:
    print("   ", format_sequence(s) or "(no call finished)")
  path = args.out or os.path.join(args.run_dir, "eval.json")
  checkpoint.write_json(path, r, indent=2)
  print(f"wrote {path}")
  return 0

"""Does a policy keep its success past the stop? Trains a finished run on, with no stop rule.

``python -m experiments.keep_check RUN --out KEEP [--env-steps 100000] [--episodes 100]``

The learning suite stops a run at its first confirmed 95 %, so its records cannot show a
policy that loses success later (the issue's "a policy that reached success keeps it"). This
copies the run folder ``RUN`` to ``KEEP`` (config, checkpoints, metrics, params; no TensorBoard),
sets its budget to the stop plus ``--env-steps``, resumes it with ``impjax train --resume
--no-stop-at-success`` (the last checkpoint is the stop's epoch whenever checkpoints and curve
evals share their period, as in the suite), evaluates the final policy on ``--episodes`` fresh
episodes (``impjax eval``) and writes ``KEEP/keep.json``: the curve evals after the stop, their
minimum and mean, and the final eval's success. ``RUN`` itself is not touched.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
from typing import Any

from impjax import checkpoint, cli
from impjax.run_logging import read_metrics

COPIED = ("config.json", "metrics.jsonl", "startup.json", "checkpoints", "params")


def post_stop_summary(rows: list[dict[str, Any]], stop_env_steps: int) -> dict[str, Any]:
  """The curve evals (``eval/episode_success``) logged after ``stop_env_steps``:
  ``{stop_env_steps, evals: [[env_steps, success], ...], min, mean}`` (min/mean None if none)."""
  evals = [
    [int(r["env_steps"]), float(r["eval/episode_success"])]
    for r in rows
    if "eval/episode_success" in r and r["env_steps"] > stop_env_steps
  ]
  values = [s for _, s in evals]
  return {
    "stop_env_steps": int(stop_env_steps),
    "evals": evals,
    "min": min(values) if values else None,
    "mean": sum(values) / len(values) if values else None,
  }


def prepare_copy(run_dir: str, out: str, extra_env_steps: int) -> int:
  """Copies ``run_dir`` to ``out`` and sets the copy's budget to its last logged env steps
  plus ``extra_env_steps``; returns those last env steps (the stop)."""
  if os.path.exists(out):
    raise ValueError(f"--out {out} exists; give the keep check a new folder")
  if checkpoint.latest_step(run_dir) is None:
    raise ValueError(f"{run_dir} has no checkpoint to train on from")
  cfg = checkpoint.read_config(run_dir)
  rows = read_metrics(run_dir)
  if not rows:
    raise ValueError(f"{run_dir} has no metrics.jsonl rows: not a finished run")
  stop = int(rows[-1]["env_steps"])
  os.makedirs(out)
  for name in COPIED:
    src = os.path.join(run_dir, name)
    if os.path.isdir(src):
      shutil.copytree(src, os.path.join(out, name))
    elif os.path.exists(src):
      shutil.copy2(src, os.path.join(out, name))
  checkpoint.write_config(out, {**cfg, "env_steps": stop + extra_env_steps})
  return stop


def main(argv: list[str] | None = None) -> int:
  parser = argparse.ArgumentParser(
    prog="python -m experiments.keep_check", description=__doc__.splitlines()[0]
  )
  parser.add_argument("run", help="a finished run folder (e.g. a suite record's run)")
  parser.add_argument("--out", required=True, help="the copy to train on (a new folder)")
  parser.add_argument("--env-steps", type=int, default=100_000, help="env steps past the stop")
  parser.add_argument("--episodes", type=int, default=100, help="final eval episodes")
  parser.add_argument("--no-progress", action="store_true", help="plain log lines")
  args = parser.parse_args(argv)
  if args.env_steps <= 0 or args.episodes <= 0:
    parser.error("--env-steps and --episodes must be positive")
  try:
    stop = prepare_copy(args.run, args.out, args.env_steps)
  except (OSError, ValueError) as e:
    print(f"error: {e}", file=sys.stderr)
    return 2
  train = ["train", "--out", args.out, "--resume", "--no-stop-at-success"]
  if cli.main(train + (["--no-progress"] if args.no_progress else [])) != 0:
    return 1
  if cli.main(["eval", args.out, "--episodes", str(args.episodes)]) != 0:
    return 1
  summary = post_stop_summary(read_metrics(args.out), stop)
  with open(os.path.join(args.out, "eval.json")) as f:
    summary["final_success"] = json.load(f)["success_rate"]
  summary["final_episodes"] = args.episodes
  with open(os.path.join(args.out, "keep.json"), "w") as f:
    json.dump(summary, f, indent=1)
  low = "n/a" if summary["min"] is None else f"{summary['min']:.2f}"
  print(
    f"after the stop at {stop:,}: {len(summary['evals'])} curve evals, min {low}; "
    f"final {100 * summary['final_success']:.0f} % on {args.episodes} episodes "
    f"({args.out}/keep.json)"
  )
  return 0


if __name__ == "__main__":
  sys.exit(main())

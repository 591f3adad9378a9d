"""A run's kept policies on many episodes each: the curve its 20-episode evals only hint at.

``python -m experiments.snapshot_evals RUN --out DIR [--episodes 100] [--seed 12345]
[--epochs 1300,1400]`` evaluates (``impjax eval RUN --epoch E``) every epoch in ``RUN/params/``
and ``RUN/snapshots/`` (kept by ``impjax train --keep-params-every-steps``), or those given,
each on the same ``--episodes`` starts, and writes ``DIR/snapshot_evals.json`` after each one
(a rerun skips the epochs already there: an interrupted sweep loses one eval at most) and
``DIR/success.png``: these evals with their binomial standard error beside the run's curve
evals and the paper's figure. Prints a table: epoch, env steps, success, max force.

Evaluating many epochs on the same starts and keeping the best one picks a lucky draw; confirm a
chosen epoch on other starts (``impjax eval RUN --epoch E --seed 1``).
"""

from __future__ import annotations

import argparse
import json
import math
import os
from collections.abc import Callable
from typing import Any

from impjax import checkpoint, plots
from impjax.reproduce import PAPER_SIM_SUCCESS
from impjax.run_logging import curve_evals, read_metrics


def env_steps_of_epochs(run_dir: str) -> dict[int, int]:
  """Each epoch's env steps: as the snapshots recorded them, else from the log's rows (an
  epoch's env steps start after the prefill, so they are not epoch times a constant)."""
  logged = {
    int(r["training/epoch"]): int(r["training/env_steps"])
    for r in read_metrics(run_dir)
    if r.get("training/epoch") is not None and r.get("training/env_steps") is not None
  }
  return {**logged, **checkpoint.snapshot_env_steps(run_dir)}


def sweep(
  run_dir: str,
  out: str,
  episodes: int,
  seed: int,
  epochs: list[int] | None = None,
  evaluate: Callable[..., dict] | None = None,
) -> dict[str, Any]:
  """Evaluates the epochs not yet in ``out/snapshot_evals.json``, saving it after each."""
  if evaluate is None:
    from impjax.eval_cli import evaluate_run as evaluate
  cfg = checkpoint.read_config(run_dir)
  wanted = checkpoint.kept_epochs(run_dir) if epochs is None else sorted(epochs)
  if not wanted:
    raise FileNotFoundError(f"{run_dir} keeps no parameters (params/ and snapshots/ are empty)")
  # Each epoch's folder; a missing epoch is one line listing the kept ones, before any eval.
  kinds = {e: checkpoint.epoch_kind(run_dir, e) for e in wanted}
  path = os.path.join(out, "snapshot_evals.json")
  os.makedirs(out, exist_ok=True)
  record: dict[str, Any] = {"run_dir": run_dir, "episodes": episodes, "seed": seed, "evals": {}}
  if os.path.exists(path):
    with open(path) as f:
      saved = json.load(f)
    if (saved.get("episodes"), saved.get("seed")) == (episodes, seed):
      record["evals"] = saved.get("evals", {})
  steps_of = env_steps_of_epochs(run_dir)
  for e, kind in kinds.items():
    if str(e) in record["evals"]:
      continue
    r = evaluate(run_dir, episodes, seed, True, kind, e)
    record["evals"][str(e)] = {
      "env_steps": steps_of.get(e),
      **{k: r[k] for k in ("success_rate", "max_force_mean", "max_force_std", "compositionality")},
      "stages_failed": r.get("stages_failed", {}),
    }
    checkpoint.write_json(path, record, indent=1)
    print(row(e, record["evals"][str(e)]), flush=True)
  record.update(task=cfg["task"], method=cfg["method"])
  return record


def row(epoch: int, ev: dict) -> str:
  steps = "-" if ev["env_steps"] is None else f"{ev['env_steps']:,}"
  force = ev["max_force_mean"]
  force_text = f"{force:.0f} ± {ev['max_force_std']:.0f} N" if math.isfinite(force) else "-"
  return f"| {epoch} | {steps} | {100 * ev['success_rate']:.0f} % | {force_text} |"


def table(record: dict) -> str:
  lines = ["| epoch | env steps | success | max force, successes |", "|---:|---:|---:|---:|"]
  evals = sorted(record["evals"].items(), key=lambda kv: int(kv[0]))
  return "\n".join(lines + [row(int(e), ev) for e, ev in evals])


def plot(record: dict, run_dir: str, path: str) -> None:
  """These evals (±1 binomial standard error) beside the run's curve evals."""
  evals = [ev for _, ev in sorted(record["evals"].items(), key=lambda kv: int(kv[0]))]
  evals = [ev for ev in evals if ev["env_steps"] is not None]
  n = record["episodes"]
  p = [ev["success_rate"] for ev in evals]
  curve = curve_evals(read_metrics(run_dir))
  lines = {
    f"{n} episodes a policy": dict(
      x=[ev["env_steps"] for ev in evals],
      mean=p,
      std=[math.sqrt(q * (1 - q) / n) for q in p],
      target=PAPER_SIM_SUCCESS.get(record["method"], {}).get(record["task"]),
    ),
    "curve evals": dict(
      x=[int(r["training/env_steps"]) for r in curve],
      mean=[r["eval/episode_success"] for r in curve],
      std=[0.0] * len(curve),
    ),
  }
  name = f"{record['task']} {record['method']} ({os.path.basename(os.path.normpath(run_dir))})"
  plots.learning_curves({name: lines}, path=path, ylabel="success (dotted: the paper's)")


def main(argv: list[str] | None = None) -> None:
  p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  p.add_argument("run", help="a run folder made by impjax train")
  p.add_argument("--out", required=True, help="folder for snapshot_evals.json and success.png")
  p.add_argument("--episodes", type=int, default=100)
  p.add_argument("--seed", type=int, default=12345)
  p.add_argument("--epochs", default=None, help="comma-separated epochs (default: every kept one)")
  args = p.parse_args(argv)
  epochs = None if args.epochs is None else [int(e) for e in args.epochs.split(",")]
  try:
    record = sweep(args.run, args.out, args.episodes, args.seed, epochs)
  except (FileNotFoundError, ValueError) as e:
    raise SystemExit(f"snapshot_evals: error: {e}") from None
  print(table(record))
  plot(record, args.run, os.path.join(args.out, "success.png"))
  print(f"wrote {args.out}/snapshot_evals.json, {args.out}/success.png")


if __name__ == "__main__":
  main()

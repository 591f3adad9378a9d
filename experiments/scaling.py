"""Wall-clock to the paper's success against ``num_envs``: rows from ``impjax reproduce`` runs.

Each run folder (``impjax reproduce --out DIR --num-envs N --stop-at-success ...``) holds
``results/<task>-<method>.json`` with, per seed, the env steps and wall-clock of the first curve
eval whose success reached the target (``time_to_success``; None if none did). This collects
one row per (run, seed):

``{"task", "method", "num_envs", "seed", "seconds_to_success", "env_steps_to_success",
"target", "env_steps", "wall_s", "preset"}``, null where the target was not reached.
``seconds_to_success`` is `train`'s wall-clock (prefill and compilation included: what a user
waits), all seeds trained at once as replicas sharing the device.

``python -m experiments.scaling RUN_DIR... --json scaling.json`` (prints a table)
"""

from __future__ import annotations

import argparse
import glob
import json
import os
import sys
from collections.abc import Sequence
from typing import Any


def rows_from_result(result: dict[str, Any]) -> list[dict[str, Any]]:
  """One row per seed of one reproduce result."""
  tts = result.get("time_to_success") or {}
  steps = tts.get("env_steps") or [None] * len(result["seeds"])
  walls = tts.get("walltime") or [None] * len(result["seeds"])
  run = result.get("run") or {}
  return [
    {
      "task": result["task"],
      "method": result["method"],
      "num_envs": result.get("num_envs"),
      "seed": int(seed),
      "seconds_to_success": None if wall is None else float(wall),
      "env_steps_to_success": None if step is None else int(step),
      "target": tts.get("target"),
      "env_steps": result.get("env_steps"),
      "wall_s": result.get("wall_s"),
      "preset": run.get("preset"),
    }
    for seed, step, wall in zip(result["seeds"], steps, walls, strict=True)
  ]


def collect(run_dirs: Sequence[str]) -> list[dict[str, Any]]:
  """Rows of every ``results/*.json`` under the run folders, by (task, method, envs, seed)."""
  rows: list[dict[str, Any]] = []
  for d in run_dirs:
    for path in sorted(glob.glob(os.path.join(d, "results", "*.json"))):
      with open(path) as f:
        rows += rows_from_result(json.load(f))
  return sorted(rows, key=lambda r: (r["task"], r["method"], r["num_envs"] or 0, r["seed"]))


def print_table(rows: Sequence[dict[str, Any]], file: Any = None) -> None:
  file = file or sys.stdout

  def f(x: Any, spec: str) -> str:
    return "-" if x is None else format(x, spec)

  print("task     method   envs  seed  s to success  env steps to success", file=file)
  for r in rows:
    print(
      f"{r['task']:8} {r['method']:8} {r['num_envs']:5} {r['seed']:5} "
      f"{f(r['seconds_to_success'], '12.0f')}  {f(r['env_steps_to_success'], '20,')}",
      file=file,
    )


def main(argv: list[str] | None = None) -> int:
  p = argparse.ArgumentParser(
    prog="python -m experiments.scaling", description=__doc__.split("\n")[0]
  )
  p.add_argument("runs", nargs="+", help="impjax reproduce run folders")
  p.add_argument("--json", default=None, help="write the rows here ({'rows': [...]})")
  p.add_argument("--device", default=None, help="recorded in the JSON (default: none)")
  args = p.parse_args(argv)
  rows = collect(args.runs)
  print_table(rows)
  if args.json is not None:
    os.makedirs(os.path.dirname(os.path.abspath(args.json)), exist_ok=True)
    with open(args.json, "w") as fh:
      json.dump({"device": args.device, "rows": rows}, fh, indent=1)
    print(f"wrote {args.json}")
  return 0


if __name__ == "__main__":
  sys.exit(main())

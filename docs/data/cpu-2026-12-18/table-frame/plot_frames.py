"""Lift's curve evals in the world frame (the suite records of docs/data/learning-suite-ln) beside
the table frame (this session's runs): ``python plot_frames.py OUT.png TABLE_RUNS_DIR``."""

import os
import sys

from impjax import plots
from impjax.run_logging import read_metrics

out, table_runs = sys.argv[1], sys.argv[2]
world_runs = os.path.join(os.path.dirname(__file__), "..", "..", "learning-suite-ln")
panels: dict = {}
for method in ("imp-hrl", "maple"):
  for seed in (0, 1, 2):
    name = f"lift-{method}-s{seed}"
    for frame, root in (("world", world_runs), ("table", table_runs)):
      run = os.path.join(root, name)
      if not os.path.exists(os.path.join(run, "metrics.jsonl")):
        continue
      rows = [r for r in read_metrics(run) if "eval/episode_success" in r]
      if rows:
        panels.setdefault(f"Lift {method} s{seed}", {})[f"{frame} frame"] = dict(
          x=[r["training/env_steps"] for r in rows],
          mean=[r["eval/episode_success"] for r in rows],
          std=[0.0] * len(rows),
          target=0.9,
        )
plots.learning_curves(panels, path=out, ylabel="eval success (32 episodes)")
print(out, sorted(panels))

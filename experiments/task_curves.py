"""Long runs against the paper: success and task-stage curves of any run folders.

``python -m experiments.task_curves RUN [RUN ...] --out DIR`` reads each run's curve evals
(metrics.jsonl, while it trains or after), prints a table (env steps trained, best curve eval
and where, the last one, the paper's simulated success for the run's task and method, the
stages the last eval reached) and writes ``DIR/success.png`` (one panel per task, one line per
run, the paper's figure dotted in the run's colour), ``DIR/stages.png`` (one panel per run, one
line per `task_stages` entry: where the failed episodes stop) and ``DIR/curves.json``.
"""

from __future__ import annotations

import argparse
import json
import os
from typing import Any

from impjax import plots
from impjax.reproduce import PAPER_SIM_SUCCESS
from impjax.run_logging import curve_evals, read_metrics

STAGE_PREFIX = "eval/stage/"


def run_curve(run_dir: str, name: str | None = None) -> dict[str, Any]:
  """A run's name (default: its folder's), task, method, seed and its curve evals: env steps,
  success and each stage. A run warm-started from another (`impjax train --init-from`) counts
  its env steps on from the source's (config.json's ``init_from``), so that the two curves
  drawn together read as one run's."""
  with open(os.path.join(run_dir, "config.json")) as f:
    cfg = json.load(f)
  rows = read_metrics(run_dir)
  evals = curve_evals(rows)
  # In the order the log first holds them (metrics.jsonl rows keep their keys sorted, so name
  # order, not `task_stages`'); records from before the stages have none.
  stages = list(
    dict.fromkeys(k[len(STAGE_PREFIX) :] for r in evals for k in r if k.startswith(STAGE_PREFIX))
  )
  offset = int((cfg.get("init_from") or {}).get("env_steps") or 0)
  return dict(
    name=name or os.path.basename(os.path.normpath(run_dir)),
    task=cfg["task"],
    method=cfg["method"],
    seed=cfg["seed"],
    env_steps_offset=offset,
    env_steps_trained=offset + int(max((r.get("training/env_steps", 0) for r in rows), default=0)),
    env_steps=[offset + int(r["training/env_steps"]) for r in evals],
    success=[r["eval/episode_success"] for r in evals],
    stages={s: [r.get(STAGE_PREFIX + s) for r in evals] for s in stages},
  )


def summarize(curve: dict[str, Any]) -> dict[str, Any]:
  """The table row of `run_curve`'s output (None where the run has no curve eval yet)."""
  success = curve["success"]
  best = max(range(len(success)), key=lambda i: success[i], default=None)
  return dict(
    name=curve["name"],
    env_steps_trained=curve["env_steps_trained"],
    evals=len(success),
    best=None if best is None else success[best],
    best_at=None if best is None else curve["env_steps"][best],
    last=success[-1] if success else None,
    paper=PAPER_SIM_SUCCESS.get(curve["method"], {}).get(curve["task"]),
    last_stages={s: v[-1] for s, v in curve["stages"].items() if v},
  )


def _pct(x: float | None) -> str:
  return "-" if x is None else f"{100 * x:.0f} %"


def table(rows: list[dict[str, Any]]) -> str:
  """A markdown table of `summarize` rows."""
  lines = [
    "| run | env steps trained | curve evals | best (at env steps) | last | paper "
    "| stages at the last |",
    "|---|---:|---:|---:|---:|---:|---|",
  ]
  for r in rows:
    best = "-" if r["best"] is None else f"{_pct(r['best'])} ({r['best_at']:,})"
    stages = ", ".join(f"{s} {_pct(v)}" for s, v in r["last_stages"].items()) or "-"
    lines.append(
      f"| {r['name']} | {r['env_steps_trained']:,} | {r['evals']} | {best} | {_pct(r['last'])} "
      f"| {_pct(r['paper'])} | {stages} |"
    )
  return "\n".join(lines)


def write(curves: list[dict[str, Any]], out: str) -> dict[str, str]:
  """success.png, stages.png and curves.json in `out`; returns their paths by name."""
  os.makedirs(out, exist_ok=True)
  success_panels: dict[str, dict[str, dict[str, Any]]] = {}
  stage_panels: dict[str, dict[str, dict[str, Any]]] = {}
  for c in curves:
    zeros = [0.0] * len(c["success"])
    success_panels.setdefault(c["task"], {})[c["name"]] = dict(
      x=c["env_steps"],
      mean=c["success"],
      std=zeros,
      target=PAPER_SIM_SUCCESS.get(c["method"], {}).get(c["task"]),
    )
    stage_panels[c["name"]] = {
      s: dict(x=c["env_steps"], mean=[float("nan") if v is None else v for v in vals], std=zeros)
      for s, vals in c["stages"].items()
    }
    stage_panels[c["name"]]["success"] = dict(x=c["env_steps"], mean=c["success"], std=zeros)
  paths = dict(
    success=os.path.join(out, "success.png"),
    stages=os.path.join(out, "stages.png"),
    json=os.path.join(out, "curves.json"),
  )
  plots.learning_curves(
    success_panels, path=paths["success"], ylabel="curve-eval success (dotted: the paper's)"
  )
  plots.learning_curves(stage_panels, path=paths["stages"], ylabel="fraction of eval episodes")
  with open(paths["json"], "w") as f:
    json.dump(dict(runs=[summarize(c) for c in curves], curves=curves), f, indent=1)
  return paths


def run_names(run_dirs: list[str]) -> list[str]:
  """Each run's folder name, with its parent's in front where two runs share one."""
  base = [os.path.basename(os.path.normpath(r)) for r in run_dirs]
  return [
    f"{os.path.basename(os.path.dirname(os.path.normpath(r)))}/{b}" if base.count(b) > 1 else b
    for r, b in zip(run_dirs, base, strict=True)
  ]


def main(argv: list[str] | None = None) -> None:
  p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  p.add_argument("runs", nargs="+", help="run folders (config.json and metrics.jsonl)")
  p.add_argument("--out", required=True, help="folder for success.png, stages.png, curves.json")
  args = p.parse_args(argv)
  for r in args.runs:  # one line for a folder that is not a run, not a traceback
    missing = [
      f for f in ("config.json", "metrics.jsonl") if not os.path.isfile(os.path.join(r, f))
    ]
    if missing:
      p.error(f"{r} is not a run folder (no {' or '.join(missing)})")
  curves = [run_curve(r, n) for r, n in zip(args.runs, run_names(args.runs), strict=True)]
  print(table([summarize(c) for c in curves]))
  for path in write(curves, args.out).values():
    print(f"wrote {path}")


if __name__ == "__main__":
  main()

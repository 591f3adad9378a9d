"""CPU learning benchmark: IMP-HRL on Lift until deterministic eval success reaches 80 %.

``python -m experiments.cpu_learning [--out runs/cpu-learning] [--seed 0] [--time-limit 10800]``

Runs ``impjax train`` with the settings below (a small batch of envs and about one SGD update
per four env steps, which suits two CPU cores), evaluating the deterministic policy on 32
freshly randomised episodes every 20 epochs, and stops at the first eval with success >=
``--stop-at`` (default: the target), or at the time limit. Then prints the learning curve as
a table (env steps, wall-clock, eval success, eval return), says whether and when the target
was reached, and writes ``curve.json`` and ``curve.png`` into the run folder. ``--resume``
continues an interrupted run (the run folder keeps checkpoints). Not a test: it takes one to
two hours on a 2-core machine, and whether a seed learns at all within that varies
(docs/results.md).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

TRAIN_ARGS = [
  "--task", "lift",
  "--method", "imp-hrl",
  "--num-envs", "32",
  "--env-steps", "2000000",
  "--eval-every", "20",
  "--eval-envs", "32",
  "--sac", "updates_per_epoch=128",
  "--sac", "batch_size=256",
  "--sac", "prefill_env_steps=4096",
  # Stability: uncapped, the first run peaked at 90.6 % and then collapsed to 6 % as alpha_s
  # climbed from 1 to 3.9 after the task started paying; a cap at 1.0 (with max_grad_norm 10)
  # starved exploration (alpha_s pinned, entropy 0.63 < 0.80 target, 0 % at 580k steps). 2.0
  # is above what exploration used (<= 1.2 after the entropy schedule) and below the collapse.
  "--sac", "max_alpha=2.0",
]  # fmt: skip


def read_curve(out: str) -> list[dict]:
  """The eval points of a run folder's metrics.jsonl."""
  rows = []
  with open(os.path.join(out, "metrics.jsonl")) as f:
    for line in f:
      m = json.loads(line)
      if "eval/episode_success" in m:
        rows.append(
          {
            "env_steps": int(m["env_steps"]),
            # Continued across --resume (training/walltime restarts with each process).
            "walltime_s": float(m.get("training/walltime_total", m["training/walltime"])),
            "success": float(m["eval/episode_success"]),
            "return": float(m["eval/episode_return"]),
            "primitive_calls": float(m.get("eval/primitive_calls", float("nan"))),
          }
        )
  return rows


def report(out: str, target: float) -> dict:
  rows = read_curve(out)
  print(f"{'env steps':>10} {'wall s':>8} {'success':>8} {'return':>8} {'calls':>6}")
  for r in rows:
    print(
      f"{r['env_steps']:>10} {r['walltime_s']:>8.0f} {100 * r['success']:>7.1f}% "
      f"{r['return']:>8.2f} {r['primitive_calls']:>6.1f}"
    )
  from impjax.metrics import reaches_target

  reached = next((r for r in rows if reaches_target(r["success"], target)), None)
  summary = {"target": target, "reached": reached, "curve": rows, "train_args": TRAIN_ARGS}
  with open(os.path.join(out, "curve.json"), "w") as f:
    json.dump(summary, f, indent=2)
  if rows:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.5))
    ax.plot([r["env_steps"] for r in rows], [100 * r["success"] for r in rows], "o-")
    ax.axhline(100 * target, ls="--", c="gray", label=f"target {100 * target:.0f} %")
    ax.set_xlabel("env steps (control steps, all envs)")
    ax.set_ylabel("deterministic eval success (%)")
    ax.set_title("IMP-HRL on Lift, CPU")
    ax.legend(loc="lower right")
    fig.tight_layout()
    fig.savefig(os.path.join(out, "curve.png"), dpi=120)
    plt.close(fig)
  if reached:
    print(
      f"reached {100 * target:.0f} % at {reached['env_steps']} env steps, "
      f"{reached['walltime_s']:.0f} s of training"
    )
  else:
    print(f"did not reach {100 * target:.0f} % in {rows[-1]['env_steps'] if rows else 0} steps")
  return summary


def main(argv: list[str] | None = None) -> int:
  p = argparse.ArgumentParser(prog="python -m experiments.cpu_learning", description=__doc__)
  p.add_argument("--out", default="runs/cpu-learning")
  p.add_argument("--target", type=float, default=0.8, help="eval success fraction to reach")
  p.add_argument(
    "--stop-at", type=float, default=None, help="stop at this eval success (default: --target)"
  )
  p.add_argument("--seed", type=int, default=None, help="training seed (a fresh run only; 0)")
  p.add_argument("--time-limit", type=float, default=3 * 3600.0, help="seconds of training")
  p.add_argument("--resume", action="store_true", help="continue the run in --out")
  p.add_argument("--env-steps", type=int, default=None, help="with --resume: extend to this many")
  p.add_argument("--report-only", action="store_true", help="only summarise --out")
  args = p.parse_args(argv)
  if args.resume and args.seed is not None:
    p.error("--seed applies to a fresh run; --resume continues the run in --out with its seed")
  if not args.report_only:
    from impjax import train_cli

    train_args = ["--resume"] if args.resume else [*TRAIN_ARGS, "--seed", str(args.seed or 0)]
    if args.resume and args.env_steps is not None:
      train_args = [*train_args, "--env-steps", str(args.env_steps)]
    parser = argparse.ArgumentParser()
    train_cli.add_arguments(parser)
    ns = parser.parse_args(
      [
        *train_args,
        "--out", args.out,
        "--stop-at-success", str(args.target if args.stop_at is None else args.stop_at),
        "--time-limit", str(args.time_limit),
        "--no-progress",
      ]
    )  # fmt: skip
    t0 = time.time()
    rc = train_cli.run(ns)
    print(f"impjax train returned {rc} after {time.time() - t0:.0f} s")
    if rc not in (0,):
      return rc
  report(args.out, args.target)
  return 0


if __name__ == "__main__":
  sys.exit(main())

"""Curves of Lift IMP-HRL variants against today's `cpu` preset on the same seeds.

``python -m experiments.compare_variants --dir DIR --variant KEY=LABEL [...]`` reads every
``DIR/lift-imp-hrl-sS-KEY/`` and the run of today's preset of the same seed already in docs/data
(s1: the session-17 keep run, s2: the learning-suite record, both trained with no stop rule past
their first 90 %), prints a table over the env steps both runs of a pair reached and writes
``DIR/compare.png`` and ``DIR/compare.json`` (the docs/data folders' compare.py call this).
"""

import argparse
import json
import os

import matplotlib
import matplotlib.ticker

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from impjax.run_logging import read_metrics  # noqa: E402

DATA = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "docs", "data")
BASELINES = {  # seed -> the run of today's preset (same seed, no stop rule past its first 90 %)
  1: os.path.join(DATA, "cpu-2026-12-18", "keep", "lift-imp-hrl-s1"),
  2: os.path.join(DATA, "learning-suite-tf", "lift-imp-hrl-s2"),
}


def curve(run_dir: str) -> list[dict]:
  """The curve-eval rows (32 episodes each) with the training figures logged last before them."""
  out, last = [], {}
  for row in read_metrics(run_dir):  # a last line cut short by a kill is dropped there
    last.update({k: v for k, v in row.items() if k.startswith("training/")})
    if "eval/episode_success" in row:
      out.append(
        dict(
          env_steps=row["env_steps"],
          success=row["eval/episode_success"],
          critic_loss=last.get("training/critic_loss"),
          alpha_s=last.get("training/alpha_s"),
        )
      )
  return out


def summary(rows: list[dict], upto: float) -> dict:
  rows = [r for r in rows if r["env_steps"] <= upto]
  first = next((r["env_steps"] for r in rows if r["success"] >= 0.9), None)
  after = [r["success"] for r in rows if first is not None and r["env_steps"] >= first]
  return dict(
    env_steps_to_90=first,
    evals_after=len(after),
    min_after=min(after) if after else None,
    mean_after=sum(after) / len(after) if after else None,
    below_80_after=sum(s < 0.8 for s in after),
    max_critic_loss=max(r["critic_loss"] for r in rows),
  )


def fmt(x) -> str:
  if x is None:
    return "-"
  if isinstance(x, int) or x > 10:
    return f"{x:,.0f}"
  return f"{x:.2f}"


def main(argv: list[str] | None = None) -> None:
  p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  p.add_argument("--dir", required=True, help="the folder of the variant runs (and the output)")
  p.add_argument("--variant", action="append", default=[], metavar="KEY=LABEL")
  p.add_argument("--baseline", default="Adam 3e-4", help="today's preset's name in the table")
  args = p.parse_args(argv)
  variants = dict(kv.split("=", 1) for kv in args.variant)
  here = args.dir
  result = {}
  fig, axes = plt.subplots(2, len(BASELINES), figsize=(10, 5.5), sharex="col")
  for col, (seed, base_dir) in enumerate(BASELINES.items()):
    base = curve(base_dir)
    runs = {f"{args.baseline} (cpu preset)": base}
    for variant, label in variants.items():
      new_dir = os.path.join(here, f"lift-imp-hrl-s{seed}-{variant}")
      rows = curve(new_dir) if os.path.exists(os.path.join(new_dir, "metrics.jsonl")) else []
      if rows:  # a run that reached its first curve eval
        runs[label] = rows
    for label, rows in runs.items():
      xs = [r["env_steps"] for r in rows]
      axes[0, col].plot(xs, [r["success"] for r in rows], marker="o", ms=3, label=label)
      axes[1, col].plot(xs, [r["critic_loss"] for r in rows], label=label)
      if rows is base:
        continue
      upto = min(rows[-1]["env_steps"], base[-1]["env_steps"])
      result[f"s{seed} {label}"] = dict(
        compared_up_to_env_steps=upto, variant=summary(rows, upto), baseline=summary(base, upto)
      )
    axes[0, col].axhline(0.9, color="grey", ls=":", lw=1)
    axes[0, col].set_title(f"lift-imp-hrl-s{seed}")
    axes[0, col].legend(loc="lower right", fontsize=7)
    axes[1, col].set_xlabel("env steps")
    axes[1, col].xaxis.set_major_formatter(
      matplotlib.ticker.FuncFormatter(lambda x, _: f"{x / 1000:.0f}k")
    )
  axes[0, 0].set_ylabel("curve eval success (32 episodes)")
  axes[1, 0].set_ylabel("critic loss")
  fig.tight_layout()
  fig.savefig(os.path.join(here, "compare.png"), dpi=110)
  with open(os.path.join(here, "compare.json"), "w") as f:
    json.dump(result, f, indent=1)
  cols = ["pair (compared up to)", "run", "env steps to 90 %", "evals after", "min after"]
  cols += ["mean after", "< 0.8 after", "max critic loss"]
  print("| " + " | ".join(cols) + " |\n|" + "---|" * len(cols))
  for pair, res in result.items():
    for which in ("baseline", "variant"):
      s = res[which]
      cells = [s["env_steps_to_90"], s["evals_after"], s["min_after"], s["mean_after"]]
      cells += [s["below_80_after"], s["max_critic_loss"]]
      name = args.baseline if which == "baseline" else pair.split(" ", 1)[1]
      print(f"| {pair.split()[0]} (to {res['compared_up_to_env_steps']:,}) | {name} | "
            + " | ".join(map(fmt, cells)) + " |")  # fmt: skip
  print("wrote compare.png, compare.json")


if __name__ == "__main__":
  main()

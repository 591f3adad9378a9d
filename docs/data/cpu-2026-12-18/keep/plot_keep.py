"""keep.png: each keep run's curve evals against env steps, the original stop marked.

``python plot_keep.py`` (from this folder; matplotlib).
"""

import json
import os

import matplotlib
import matplotlib.ticker

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
STOPS = {"door-imp-hrl-s2": 55_296, "lift-imp-hrl-s1": 86_016}  # the suite records' stops

fig, axes = plt.subplots(1, len(STOPS), figsize=(9, 3.2), sharey=True)
for ax, (run, stop) in zip(axes, STOPS.items(), strict=True):
  with open(os.path.join(HERE, run, "metrics.jsonl")) as f:
    rows = [json.loads(line) for line in f]
  evals = [(r["env_steps"], r["eval/episode_success"]) for r in rows if "eval/episode_success" in r]
  with open(os.path.join(HERE, run, "eval.json")) as f:
    final = json.load(f)["success_rate"]
  ax.plot(*zip(*evals, strict=True), marker="o", ms=3, label="curve eval (32 episodes)")
  ax.axvline(stop, color="k", ls="--", lw=1, label=f"suite stop ({stop:,})")
  ax.plot([evals[-1][0]], [final], "r*", ms=10, label=f"100 episodes at the end: {final:.0%}")
  ax.axhline(0.9, color="grey", ls=":", lw=1)
  ax.set_title(run)
  ax.set_xlabel("env steps")
  ax.xaxis.set_major_formatter(matplotlib.ticker.FuncFormatter(lambda x, _: f"{x / 1000:.0f}k"))
  ax.legend(loc="lower right", fontsize=7)
axes[0].set_ylabel("eval success")
fig.tight_layout()
fig.savefig(os.path.join(HERE, "keep.png"), dpi=110)
print("wrote keep.png")

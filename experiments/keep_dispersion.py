"""After a run's first success, do its curve evals swing more than their episode count explains?

``python -m experiments.keep_dispersion RUN [RUN ...] [--threshold 0.9] [--json OUT.json]``

A curve eval scores ``eval_envs`` fresh episodes (config.json), so even a policy whose success
rate never changes moves between evals: at 92 % on 32 episodes, one eval in ten lands below
84 %. For each run this takes the curve evals after its first eval at ``--threshold`` or above,
pools their successes into one rate p and asks whether they spread more than binomial draws of
``eval_envs`` episodes at p would (the chi-square dispersion test: sum over evals of
(k - n p)^2 / (n p (1 - p)) on m - 1 degrees of freedom). A small p-value says the policy's
success itself moves after it first reached the threshold; a large one says the swings are the
evals' sampling noise about one rate, so the policy keeps its success at that rate.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from typing import Any

from scipy import stats

from experiments.keep_check import post_stop_summary
from impjax import checkpoint
from impjax.run_logging import read_metrics


def binomial_dispersion(successes: list[int], episodes: int) -> dict[str, Any]:
  """Chi-square test of ``successes`` (per eval, each of ``episodes`` episodes) against one
  binomial rate: ``{evals, pooled, chi2, dof, p_value, variance_ratio}`` (observed variance of
  the per-eval counts over the binomial one; 1 when they spread as sampling alone would)."""
  m = len(successes)
  if m < 2:
    raise ValueError(f"the dispersion test needs at least 2 evals, got {m}")
  if episodes <= 0 or any(not 0 <= k <= episodes for k in successes):
    raise ValueError(f"each eval's successes must lie in [0, {episodes}]: {successes}")
  p = sum(successes) / (m * episodes)
  binomial_var = episodes * p * (1.0 - p)
  if binomial_var == 0.0:  # every eval all-success (or all-failure): no spread at all
    chi2, p_value, ratio = 0.0, 1.0, 1.0
  else:
    chi2 = sum((k - episodes * p) ** 2 for k in successes) / binomial_var
    p_value = float(stats.chi2.sf(chi2, m - 1))
    ratio = chi2 / (m - 1)  # the sample variance (m - 1 denominator) over n p (1 - p)
  return {
    "evals": m,
    "pooled": p,
    "chi2": chi2,
    "dof": m - 1,
    "p_value": p_value,
    "variance_ratio": ratio,
  }


def first_reaching(rows: list[dict[str, Any]], threshold: float) -> int | None:
  """Env steps of the first curve eval at ``threshold`` or above (None if none)."""
  for r in rows:
    if r.get("eval/episode_success", float("nan")) >= threshold:
      return int(r["env_steps"])
  return None


def run_dispersion(run_dir: str, threshold: float) -> dict[str, Any]:
  """The test over ``run_dir``'s curve evals after its first at ``threshold``."""
  episodes = int(checkpoint.read_config(run_dir)["eval_envs"])  # first: names a non-run folder
  rows = read_metrics(run_dir)
  first = first_reaching(rows, threshold)
  out: dict[str, Any] = {"run": run_dir, "episodes_per_eval": episodes, "first": first}
  if first is None:
    return {**out, "note": f"no curve eval reached {threshold}"}
  after = post_stop_summary(rows, first)
  out.update(env_steps_last=int(rows[-1]["env_steps"]), min=after["min"], mean=after["mean"])
  if len(after["evals"]) < 2:
    return {**out, "evals": len(after["evals"]), "note": "fewer than 2 curve evals after it"}
  counts = [round(s * episodes) for _, s in after["evals"]]
  out.update(binomial_dispersion(counts, episodes))
  final = os.path.join(run_dir, "eval.json")
  if os.path.exists(final):
    with open(final) as f:
      out["final_success"] = json.load(f)["success_rate"]
  return out


def _cell(row: dict[str, Any], key: str, fmt: str) -> str:
  return format(row[key], fmt) if row.get(key) is not None else "-"


def main(argv: list[str] | None = None) -> int:
  parser = argparse.ArgumentParser(
    prog="python -m experiments.keep_dispersion", description=__doc__.splitlines()[0]
  )
  parser.add_argument("runs", nargs="+", help="run folders (config.json + metrics.jsonl)")
  parser.add_argument("--threshold", type=float, default=0.9, help="first success (default 0.9)")
  parser.add_argument("--json", help="write the rows here")
  args = parser.parse_args(argv)
  rows = []
  for run in args.runs:
    try:
      rows.append(run_dispersion(run, args.threshold))
    except (OSError, KeyError, ValueError) as e:
      print(f"error: {run}: {e}", file=sys.stderr)
      return 2
  print("| run | first >= thr | last | evals after | min | mean (pooled) | var ratio | p | final |")
  print("|---|---:|---:|---:|---:|---:|---:|---:|---:|")
  for r in rows:
    print(
      f"| {r['run']} | {_cell(r, 'first', ',')} | {_cell(r, 'env_steps_last', ',')} | "
      f"{_cell(r, 'evals', 'd')} | {_cell(r, 'min', '.2f')} | {_cell(r, 'pooled', '.3f')} | "
      f"{_cell(r, 'variance_ratio', '.2f')} | {_cell(r, 'p_value', '.3f')} | "
      f"{_cell(r, 'final_success', '.2f')} |" + (f" {r['note']}" if "note" in r else "")
    )
  if args.json:
    with open(args.json, "w") as f:
      json.dump({"threshold": args.threshold, "rows": rows}, f, indent=1)
  return 0


if __name__ == "__main__":
  sys.exit(main())

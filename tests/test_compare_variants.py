"""experiments.compare_variants: the curve rows it reads and the summary it compares."""

from __future__ import annotations

import json

import pytest

from experiments import compare_variants


def test_curve_keeps_the_last_training_figures_before_each_eval(tmp_path):
  rows = [
    {"env_steps": 10, "training/critic_loss": 1.0, "training/alpha_s": 2.0},
    {"env_steps": 20, "training/critic_loss": 3.0, "eval/episode_success": 0.5},
    {"env_steps": 30, "training/critic_loss": 4.0, "training/alpha_s": 1.0},
    {"env_steps": 40, "eval/episode_success": 0.9},
  ]
  (tmp_path / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
  out = compare_variants.curve(str(tmp_path))
  assert out == [
    {"env_steps": 20, "success": 0.5, "critic_loss": 3.0, "alpha_s": 2.0},
    {"env_steps": 40, "success": 0.9, "critic_loss": 4.0, "alpha_s": 1.0},
  ]


def test_summary_counts_from_the_first_90_up_to_the_bound():
  rows = [
    {"env_steps": s, "success": v, "critic_loss": c}
    for s, v, c in [(10, 0.2, 1.0), (20, 0.9, 2.0), (30, 0.7, 5.0), (40, 1.0, 3.0), (50, 0.1, 9.0)]
  ]
  out = compare_variants.summary(rows, upto=40)
  assert out["env_steps_to_90"] == 20 and out["evals_after"] == 3
  assert out["min_after"] == 0.7 and out["mean_after"] == pytest.approx(2.6 / 3)
  assert out["below_80_after"] == 1 and out["max_critic_loss"] == 5.0  # 50 is past the bound
  never = compare_variants.summary(rows[:1], upto=40)
  assert never["env_steps_to_90"] is None and never["min_after"] is None

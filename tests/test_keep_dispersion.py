"""experiments.keep_dispersion: the chi-square test of curve evals against one binomial rate."""

from __future__ import annotations

import json
import math

import pytest

from experiments import keep_dispersion
from impjax import checkpoint


def test_two_evals_far_apart_are_overdispersed():
  # 8 and 2 of 10: pooled 0.5, n p (1 - p) = 2.5, chi2 = (3^2 + 3^2) / 2.5 = 7.2 on 1 dof,
  # whose tail is erfc(sqrt(7.2 / 2)).
  out = keep_dispersion.binomial_dispersion([8, 2], 10)
  assert out["pooled"] == pytest.approx(0.5)
  assert out["chi2"] == pytest.approx(7.2)
  assert out["dof"] == 1
  assert out["p_value"] == pytest.approx(math.erfc(math.sqrt(3.6)), rel=1e-9)
  assert out["variance_ratio"] == pytest.approx(7.2)


def test_three_dof_tail_matches_the_closed_form():
  # 29, 27, 31, 25 of 32: pooled 112/128 = 0.875, n p (1 - p) = 3.5, deviations 1, -1, 3, -3:
  # chi2 = 20 / 3.5 on 3 dof; for odd dof 3, sf(x) = erfc(sqrt(x/2)) + sqrt(2x/pi) exp(-x/2).
  out = keep_dispersion.binomial_dispersion([29, 27, 31, 25], 32)
  x = 20 / 3.5
  assert out["chi2"] == pytest.approx(x)
  expected = math.erfc(math.sqrt(x / 2)) + math.sqrt(2 * x / math.pi) * math.exp(-x / 2)
  assert out["p_value"] == pytest.approx(expected, rel=1e-9)
  assert out["variance_ratio"] == pytest.approx(x / 3)


def test_equal_and_all_success_evals_show_no_spread():
  same = keep_dispersion.binomial_dispersion([5, 5, 5], 10)
  assert same["chi2"] == 0.0 and same["p_value"] == pytest.approx(1.0)
  full = keep_dispersion.binomial_dispersion([32, 32], 32)
  assert full["pooled"] == 1.0 and full["chi2"] == 0.0 and full["p_value"] == 1.0


@pytest.mark.parametrize("counts, n", [([5], 10), ([11, 3], 10), ([1, -1], 10), ([1, 1], 0)])
def test_bad_counts_are_refused(counts, n):
  with pytest.raises(ValueError):
    keep_dispersion.binomial_dispersion(counts, n)


def _run(path, rows, eval_envs=4, final=None):
  checkpoint.write_config(str(path), {"task": "lift", "eval_envs": eval_envs})
  with open(path / "metrics.jsonl", "w") as f:
    f.writelines(json.dumps(r) + "\n" for r in rows)
  if final is not None:
    (path / "eval.json").write_text(json.dumps({"success_rate": final}))
  return str(path)


def test_run_takes_the_evals_after_the_first_at_the_threshold(tmp_path, capsys):
  rows = [
    {"env_steps": 10, "eval/episode_success": 0.25},
    {"env_steps": 20, "eval/episode_success": 1.0},  # first >= 0.9: the evals after it count
    {"env_steps": 25},
    {"env_steps": 30, "eval/episode_success": 0.75},
    {"env_steps": 40, "eval/episode_success": 0.25},
  ]
  run = _run(tmp_path / "a", rows, final=0.6)
  out = keep_dispersion.run_dispersion(run, 0.9)
  assert out["first"] == 20 and out["env_steps_last"] == 40
  # 3 and 1 of 4: pooled 0.5, n p (1 - p) = 1, chi2 = 1 + 1 = 2.
  assert out["evals"] == 2 and out["chi2"] == pytest.approx(2.0)
  assert out["min"] == 0.25 and out["final_success"] == 0.6
  never = keep_dispersion.run_dispersion(_run(tmp_path / "b", rows[:1]), 0.9)
  assert never["first"] is None and "no curve eval reached" in never["note"]
  assert keep_dispersion.main([run, str(tmp_path / "b"), "--json", str(tmp_path / "o.json")]) == 0
  table = capsys.readouterr().out
  assert "| 20 | 40 | 2 | 0.25 | 0.500 | 2.00 |" in table and "no curve eval reached" in table
  assert len(json.loads((tmp_path / "o.json").read_text())["rows"]) == 2


def test_a_folder_without_config_is_an_error(tmp_path, capsys):
  assert keep_dispersion.main([str(tmp_path)]) == 2
  assert "not a run folder" in capsys.readouterr().err

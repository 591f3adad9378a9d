"""experiments.keep_check: the copy it trains on and the summary of the evals past the stop."""

from __future__ import annotations

import json

import pytest

from experiments import keep_check
from impjax import checkpoint


def _finished_run(path, rows):
  (path / "checkpoints" / "100").mkdir(parents=True)
  (path / "params" / "100").mkdir(parents=True)
  (path / "tb").mkdir()
  checkpoint.write_config(str(path), {"task": "door", "env_steps": 1_000_000})
  with open(path / "metrics.jsonl", "w") as f:
    f.writelines(json.dumps(r) + "\n" for r in rows)


ROWS = [
  {"env_steps": 14_336, "eval/episode_success": 0.0},
  {"env_steps": 50_000},
  {"env_steps": 55_296, "eval/episode_success": 1.0},  # the stop
]


def test_post_stop_summary_takes_only_the_evals_after_the_stop():
  rows = ROWS + [
    {"env_steps": 60_000},
    {"env_steps": 65_536, "eval/episode_success": 0.75},
    {"env_steps": 75_776, "eval/episode_success": 0.5},
  ]
  out = keep_check.post_stop_summary(rows, 55_296)
  assert out["evals"] == [[65_536, 0.75], [75_776, 0.5]]
  assert out["min"] == 0.5 and out["mean"] == pytest.approx(0.625)
  none = keep_check.post_stop_summary(ROWS, 55_296)
  assert none["evals"] == [] and none["min"] is None and none["mean"] is None


def test_prepare_copy_extends_the_copy_and_leaves_the_run_alone(tmp_path):
  run, out = tmp_path / "run", tmp_path / "keep"
  _finished_run(run, ROWS)
  assert keep_check.prepare_copy(str(run), str(out), 20_480) == 55_296
  assert checkpoint.read_config(str(out))["env_steps"] == 55_296 + 20_480
  assert checkpoint.read_config(str(run))["env_steps"] == 1_000_000  # untouched
  assert checkpoint.latest_step(str(out)) == 100 and not (out / "tb").exists()
  with pytest.raises(ValueError, match="exists"):
    keep_check.prepare_copy(str(run), str(out), 20_480)


def test_keep_check_refuses_a_folder_without_a_checkpoint(tmp_path, capsys):
  run = tmp_path / "run"
  run.mkdir()
  checkpoint.write_config(str(run), {"task": "door", "env_steps": 1000})
  code = keep_check.main([str(run), "--out", str(tmp_path / "keep"), "--no-progress"])
  assert code == 2 and "no checkpoint" in capsys.readouterr().err
  assert not (tmp_path / "keep").exists()

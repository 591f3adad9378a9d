"""experiments.task_curves: the curve it reads from a run folder, its summary row and files."""

from __future__ import annotations

import json

import pytest

from experiments import task_curves


def _run(folder, task, method, rows, **config):
  folder.mkdir(parents=True)
  config = {"task": task, "method": method, "seed": 3, **config}
  (folder / "config.json").write_text(json.dumps(config))
  (folder / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
  return str(folder)


ROWS = [
  {"training/env_steps": 512.0, "training/epoch": 1},
  {
    "training/env_steps": 1024.0,
    "eval/episode_success": 0.1,
    "eval/stage/table_contact": 1.0,
    "eval/stage/wiped_half": 0.4,
  },
  {"training/env_steps": 1536.0, "eval/episode_success": 0.3, "eval/stage/table_contact": 1.0},
  {"training/env_steps": 2048.0, "eval/episode_success": 0.2, "eval/stage/wiped_half": 0.9},
  {"training/env_steps": 2560.0, "training/epoch": 5},
]


def test_curve_and_summary_of_a_run(tmp_path):
  run = _run(tmp_path / "a" / "wipe-maple-s3", "wipe", "maple", ROWS)
  curve = task_curves.run_curve(run)
  assert curve["name"] == "wipe-maple-s3" and curve["env_steps_trained"] == 2560
  assert curve["env_steps"] == [1024, 1536, 2048] and curve["success"] == [0.1, 0.3, 0.2]
  # Stages in the order the log first holds them; an eval that lacks one has None there.
  assert curve["stages"] == {"table_contact": [1.0, 1.0, None], "wiped_half": [0.4, None, 0.9]}
  row = task_curves.summarize(curve)
  assert (row["best"], row["best_at"], row["last"]) == (0.3, 1536, 0.2)
  assert row["paper"] == 0.42  # MAPLE's Wipe in the paper's table
  assert row["last_stages"] == {"table_contact": None, "wiped_half": 0.9}
  line = task_curves.table([row]).splitlines()[-1]
  assert "| wipe-maple-s3 | 2,560 | 3 | 30 % (1,536) | 20 % | 42 % |" in line


def test_a_run_with_no_eval_yet_and_shared_folder_names(tmp_path):
  runs = [
    _run(tmp_path / "x" / "cleanup-imp-hrl-s0", "cleanup", "imp-hrl", ROWS[:1]),
    _run(tmp_path / "y" / "cleanup-imp-hrl-s0", "cleanup", "imp-hrl", ROWS),
  ]
  assert task_curves.run_names(runs) == ["x/cleanup-imp-hrl-s0", "y/cleanup-imp-hrl-s0"]
  row = task_curves.summarize(task_curves.run_curve(runs[0]))
  assert row["best"] is None and row["last"] is None and row["paper"] == 0.87
  assert "| - | - | 87 % | - |" in task_curves.table([row])
  task_curves.main([*runs, "--out", str(tmp_path / "out")])
  out = json.loads((tmp_path / "out" / "curves.json").read_text())
  assert [r["name"] for r in out["runs"]] == task_curves.run_names(runs)
  assert (tmp_path / "out" / "success.png").stat().st_size > 0
  assert (tmp_path / "out" / "stages.png").stat().st_size > 0


def test_a_warm_started_run_counts_on_from_its_sources_env_steps(tmp_path):
  init = {"run": "/runs/src", "epoch": 7, "env_steps": 100_000}
  run = _run(tmp_path / "cont", "cleanup", "maple", ROWS, init_from=init)
  curve = task_curves.run_curve(run)
  assert curve["env_steps"] == [101_024, 101_536, 102_048]
  assert curve["env_steps_trained"] == 102_560 and curve["env_steps_offset"] == 100_000
  assert task_curves.summarize(curve)["best_at"] == 101_536
  # A source without a recorded count (no metrics row at its epoch): no offset.
  bare = _run(tmp_path / "bare", "cleanup", "maple", ROWS, init_from={**init, "env_steps": None})
  assert task_curves.run_curve(bare)["env_steps"] == [1024, 1536, 2048]


def test_a_folder_that_is_not_a_run_is_a_one_line_error(tmp_path, capsys):
  with pytest.raises(SystemExit) as e:
    task_curves.main([str(tmp_path), "--out", str(tmp_path / "out")])
  err = capsys.readouterr().err.strip().splitlines()
  assert e.value.code == 2 and "is not a run folder (no config.json or metrics.jsonl)" in err[-1]
  assert not (tmp_path / "out").exists()

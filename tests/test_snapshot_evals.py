"""experiments.snapshot_evals: which epochs it evaluates, their env steps, resuming a sweep."""

import json

import numpy as np
import pytest

from experiments import snapshot_evals
from impjax import checkpoint


@pytest.fixture
def run_with_snapshots(tmp_path):
  run = tmp_path / "run"
  checkpoint.write_config(str(run), {"task": "wipe", "method": "imp-hrl", "sac": {}})
  for kind, epoch in (("params", 60), ("params", 80), (checkpoint.SNAPSHOTS, 20)):
    checkpoint.save_tree(str(run), kind, epoch, {"w": np.zeros(2, np.float32)})
  # Epochs start after a 4,096-step prefill: epoch 60 is 4,096 + 60 * 512 env steps.
  rows = [
    {"env_steps": s, "training/epoch": e, "training/env_steps": s}
    for e, s in ((20, 14336), (60, 34816), (80, 45056))
  ] + [{"env_steps": 45056, "training/env_steps": 45056, "eval/episode_success": 0.25}]
  (run / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
  return str(run)


def _fake_evaluate(calls):
  def evaluate(run_dir, episodes, seed, deterministic, kind, epoch):
    calls.append((kind, epoch, episodes, seed))
    return {
      "success_rate": epoch / 100,
      "max_force_mean": float("nan") if epoch == 20 else 10.0 * epoch,
      "max_force_std": 1.0,
      "compositionality": 0.5,
      "stages_failed": {"wiped_half": 1.0},
    }

  return evaluate


def test_every_kept_epoch_once_with_its_env_steps_and_a_rerun_skips_them(
  run_with_snapshots, tmp_path
):
  out = str(tmp_path / "out")
  calls = []
  record = snapshot_evals.sweep(run_with_snapshots, out, 40, 3, evaluate=_fake_evaluate(calls))
  # params/ and snapshots/ both, each from the folder that holds it, in epoch order.
  assert calls == [("snapshots", 20, 40, 3), ("params", 60, 40, 3), ("params", 80, 40, 3)]
  assert [record["evals"][e]["env_steps"] for e in ("20", "60", "80")] == [14336, 34816, 45056]
  assert record["evals"]["60"]["success_rate"] == 0.6
  saved = json.load(open(f"{out}/snapshot_evals.json"))
  assert saved["evals"]["80"] == record["evals"]["80"] and list(saved["evals"]) == [
    "20",
    "60",
    "80",
  ]
  table = snapshot_evals.table(record)
  assert "| 20 | 14,336 | 20 % | - |" in table and "| 80 | 45,056 | 80 % | 800 ± 1 N |" in table
  snapshot_evals.plot(record, run_with_snapshots, f"{out}/success.png")
  assert (tmp_path / "out" / "success.png").stat().st_size > 0

  calls.clear()
  snapshot_evals.sweep(run_with_snapshots, out, 40, 3, evaluate=_fake_evaluate(calls))
  assert calls == []  # every epoch already there
  snapshot_evals.sweep(run_with_snapshots, out, 40, 4, evaluate=_fake_evaluate(calls))
  assert len(calls) == 3  # other starts: the saved evals do not count for them


def test_an_epoch_not_kept_is_refused_before_any_eval(run_with_snapshots, tmp_path):
  calls = []
  with pytest.raises(FileNotFoundError, match="hold: 20, 60, 80"):
    snapshot_evals.sweep(
      run_with_snapshots, str(tmp_path / "o"), 10, 0, [60, 70], _fake_evaluate(calls)
    )
  assert calls == []

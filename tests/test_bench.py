"""The bench's bookkeeping: cross-row ratios and the JSON it keeps when cut off (no timing)."""

import json

from experiments import bench


def _rows():
  return [
    bench._row("lift", "mujoco-c", 1, physics_steps_per_s=50.0),
    bench._row("lift", "mjx", 8, physics_steps_per_s=200.0, control_steps_per_s=10.0),
    bench._row("lift", "mjx-raw", 8, physics_steps_per_s=300.0),
    bench._row("lift", "mjx-replay", 8, physics_steps_per_s=220.0),
    bench._row("lift", "mujoco-c-rollout", 8, physics_steps_per_s=400.0),
  ]


def test_ratios_by_hand():
  rows = _rows()
  bench.annotate_ratios(rows)
  env = rows[1]
  assert env["ratio_vs_c_mj_step"] == 200.0 / 50.0
  assert env["ratio_vs_c_rollout"] == 200.0 / 400.0
  assert env["controller_overhead"] == 300.0 / 200.0
  assert env["overhead_same_trajectory"] == 220.0 / 200.0
  # Ratios belong to the controlled rows only.
  assert "controller_overhead" not in rows[2] and "overhead_same_trajectory" not in rows[3]


def test_partial_json_then_complete(tmp_path):
  path = tmp_path / "out" / "bench.json"
  rows = _rows()[:3]
  bench.save_json(path, "cpu", {"inverse": "lapack"}, rows, complete=False)
  first = json.loads(path.read_text())
  assert first["complete"] is False and len(first["rows"]) == 3
  assert first["rows"][1]["controller_overhead"] == 1.5
  assert "overhead_same_trajectory" not in first["rows"][1]  # no replay row yet
  rows = rows + _rows()[3:]
  bench.save_json(path, "cpu", {"inverse": "lapack"}, rows, complete=True)
  final = json.loads(path.read_text())
  assert final["complete"] is True and len(final["rows"]) == 5
  assert final["env_overrides"] == {"inverse": "lapack"}
  assert final["rows"][1]["overhead_same_trajectory"] == 1.1
  assert not list(tmp_path.glob("out/*.tmp"))
  bench.save_json(None, "cpu", {}, rows, complete=True)  # no --json: nothing to do

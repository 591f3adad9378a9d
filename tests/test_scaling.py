"""experiments.scaling: reproduce results -> one row per seed (null where not reached)."""

import json

from experiments import scaling


def _result(num_envs, steps, walls):
  return {
    "task": "lift",
    "method": "imp-hrl",
    "seeds": [0, 1, 2],
    "num_envs": num_envs,
    "env_steps": 1000,
    "wall_s": 60.0,
    "time_to_success": {"target": 1.0, "env_steps": steps, "walltime": walls},
    "run": {"preset": "massive"},
  }


def test_rows_per_seed_with_nulls(tmp_path, capsys):
  for n, steps, walls in ((512, [300, None, 500], [3.0, None, 5.0]), (128, [None] * 3, [None] * 3)):
    d = tmp_path / f"scaling-{n}" / "results"
    d.mkdir(parents=True)
    (d / "lift-imp-hrl.json").write_text(json.dumps(_result(n, steps, walls)))
  out = tmp_path / "scaling.json"
  assert (
    scaling.main([str(p) for p in sorted(tmp_path.glob("scaling-*"))] + ["--json", str(out)]) == 0
  )
  rows = json.loads(out.read_text())["rows"]
  assert [(r["num_envs"], r["seed"]) for r in rows] == [(128, 0), (128, 1), (128, 2), (512, 0),
                                                        (512, 1), (512, 2)]  # fmt: skip
  assert rows[3]["seconds_to_success"] == 3.0 and rows[3]["env_steps_to_success"] == 300
  assert rows[4]["seconds_to_success"] is None and rows[4]["env_steps_to_success"] is None
  assert all(r["seconds_to_success"] is None for r in rows[:3])
  keys = {"task", "method", "num_envs", "seed", "seconds_to_success", "env_steps_to_success"}
  assert keys <= set(rows[0]) and rows[0]["preset"] == "massive"
  assert "lift" in capsys.readouterr().out

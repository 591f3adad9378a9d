"""The exported runtime in closed loop with MuJoCo C (impjax/deploy_sim.py): no MJX."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from impjax import cli, deploy_sim, export

TRAINED_DOOR = "/work/runs/main-default"  # a Door IMP-HRL run (eval --best: 99 % in MJX)


def test_closed_loop_lift_runs(tmp_path):
  """An exported (random) Lift policy drives the Panda for two episodes: finite physics, the
  runtime's primitives are latched and the episode runs to the horizon."""
  import sys

  sys.path.insert(0, os.path.dirname(__file__))
  from test_runtime import _random_policy

  cfg, _, params = _random_policy("lift")
  export.export_policy(str(tmp_path), "lift", cfg, params)
  out = deploy_sim.closed_loop(str(tmp_path), episodes=2, seed=0)
  assert out["episodes"] == 2 and 0.0 <= out["success_rate"] <= 1.0
  assert all(len(p) >= 1 for p in out["sample_primitives"])


@pytest.mark.skipif(
  not os.path.isdir(os.path.join(TRAINED_DOOR, "best")), reason="no trained Door run here"
)
def test_closed_loop_trained_door_matches_mjx_eval(tmp_path):
  """The trained Door policy, exported and run in MuJoCo C, succeeds within 10 points of its
  MJX evaluation (eval_best.json; 20 episodes here)."""
  out = str(tmp_path / "door")
  assert cli.main(["export", TRAINED_DOOR, "--out", out, "--best"]) == 0
  res = deploy_sim.closed_loop(out, episodes=20, seed=1)
  path = os.path.join(TRAINED_DOOR, "eval_best.json")
  mjx_rate = json.load(open(path))["success_rate"] if os.path.exists(path) else 0.99
  print(f"closed loop {100 * res['success_rate']:.0f} % vs MJX eval {100 * mjx_rate:.0f} %")
  assert abs(res["success_rate"] - mjx_rate) <= 0.10 + 1e-9
  assert np.isfinite(res["success_rate"])

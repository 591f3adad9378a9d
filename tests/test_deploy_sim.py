"""The exported runtime in closed loop with MuJoCo C (impjax/deploy_sim.py): no MJX."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from impjax import cli, deploy_sim, export

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
# Trained runs committed by the learning suite (config.json, final params/, eval.json: `impjax
# eval` in MJX on 100 episodes), so the closed-loop check runs everywhere, CI included.
SUITE_RECORDS = os.path.join(ROOT, "docs", "data", "learning-suite")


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


@pytest.mark.parametrize("run", ["door-imp-hrl-s0", "lift-imp-hrl-s0"])
def test_closed_loop_trained_policy_matches_mjx_eval(tmp_path, run):
  """A trained IMP-HRL policy, exported and run by the numpy runtime in MuJoCo C for 40
  episodes, succeeds within 10 points of its MJX evaluation (the record's eval.json, 100
  episodes). 40, not 20: one episode is then 2.5 points, so a platform's float differences
  flipping one episode cannot decide the check."""
  record = os.path.join(SUITE_RECORDS, run)
  if not os.path.isdir(os.path.join(record, "params")):
    pytest.skip(f"{record} is not in this checkout")
  out = str(tmp_path / run)
  assert cli.main(["export", record, "--out", out]) == 0
  res = deploy_sim.closed_loop(out, episodes=40, seed=0)
  with open(os.path.join(record, "eval.json")) as f:
    mjx_rate = json.load(f)["success_rate"]
  print(f"{run}: closed loop {100 * res['success_rate']:.0f} % vs MJX eval {100 * mjx_rate:.0f} %")
  assert np.isfinite(res["success_rate"])
  assert abs(res["success_rate"] - mjx_rate) <= 0.10 + 1e-9

"""`impjax eval` on a committed learning-suite record gives the record's own eval.json back: the
env, the policy network and the evaluator of today's code still reproduce a published result
(one 100-episode Door eval, ~1-2 min cold on 2 cores)."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest
from conftest import default_level_environ

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
RECORD = os.path.join(ROOT, "docs", "data", "learning-suite-tf", "door-imp-hrl-s0")


def test_eval_of_the_door_record_reproduces_its_eval_json(tmp_path):
  """A main-command policy (learning-suite-tf's Door IMP-HRL s0: 96 % on these 100 starts,
  83 ± 50 N). Same starts, same params: on the platform that wrote it the figures are equal;
  another CPU's float order can flip a few episodes of a contact-rich rollout (a Wipe policy gave
  6, 7 and 10 of 40 under three compilations, session 21), hence 8 points and 20 % of the force:
  to pass, a changed env or policy path must still open the door in 88 of these 100 episodes, at
  66-100 N. Run as `impjax eval` in a subprocess at XLA's default level (the suite compiles at
  level 0): 100 episodes of Door are run-bound, 1.8x slower at level 0."""
  if not os.path.isdir(os.path.join(RECORD, "params")):
    pytest.skip(f"{RECORD} is not in this checkout")
  with open(os.path.join(RECORD, "eval.json")) as f:
    recorded = json.load(f)
  out = tmp_path / "eval.json"
  proc = subprocess.run(
    [sys.executable, "-m", "impjax.cli", "eval", RECORD, "--episodes", "100", "--out", str(out)],
    env=default_level_environ(), capture_output=True, text=True, timeout=1200,
  )  # fmt: skip
  assert proc.returncode == 0, proc.stderr
  got = json.loads(out.read_text())
  assert got["episodes"] == recorded["episodes"] == 100
  assert got["params_epoch"] == recorded["params_epoch"]
  assert abs(got["success_rate"] - recorded["success_rate"]) <= 0.08 + 1e-9
  assert got["max_force_mean"] == pytest.approx(recorded["max_force_mean"], rel=0.20)
  # The figure of a trained policy, not of an eval that lost it.
  assert got["success_rate"] >= 0.85
  # The phase lines go to stderr, in order, and the results to stdout.
  phases = ["loading", "compiling the evaluator", "running the episodes", "done"]
  where = [proc.stderr.find(p) for p in phases]
  assert -1 not in where and where == sorted(where), proc.stderr
  assert "success rate" in proc.stdout and "success rate" not in proc.stderr

"""`impjax eval` on a committed learning-suite record gives the record's own eval.json back: the
env, the policy network and the evaluator of today's code still reproduce a published result
(one 100-episode Door eval, ~1-2 min cold on 2 cores)."""

from __future__ import annotations

import json
import os

import pytest

from impjax import cli

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
RECORD = os.path.join(ROOT, "docs", "data", "learning-suite-tf", "door-imp-hrl-s0")


def test_eval_of_the_door_record_reproduces_its_eval_json(tmp_path, capsys):
  """The README's main-command policy (96 % on these 100 starts, 83 ± 50 N). Same starts, same
  params: on the platform that wrote it the figures are equal; another CPU's float order can
  flip a few episodes of a contact-rich rollout (a Wipe policy gave 6, 7 and 10 of 40 under
  three compilations, session 21), hence 8 points and 20 % of the force: to pass, a changed env
  or policy path must still open the door in 88 of these 100 episodes, at 66-100 N."""
  if not os.path.isdir(os.path.join(RECORD, "params")):
    pytest.skip(f"{RECORD} is not in this checkout")
  with open(os.path.join(RECORD, "eval.json")) as f:
    recorded = json.load(f)
  out = tmp_path / "eval.json"
  assert cli.main(["eval", RECORD, "--episodes", "100", "--out", str(out)]) == 0
  got = json.loads(out.read_text())
  assert got["episodes"] == recorded["episodes"] == 100
  assert got["params_epoch"] == recorded["params_epoch"]
  assert abs(got["success_rate"] - recorded["success_rate"]) <= 0.08 + 1e-9
  assert got["max_force_mean"] == pytest.approx(recorded["max_force_mean"], rel=0.20)
  # The figure of a trained policy, not of an eval that lost it.
  assert got["success_rate"] >= 0.85
  # The phase lines go to stderr, in order, and the results to stdout.
  io = capsys.readouterr()
  phases = ["loading", "compiling the evaluator", "running the episodes", "done"]
  where = [io.err.find(p) for p in phases]
  assert -1 not in where and where == sorted(where), io.err
  assert "success rate" in io.out and "success rate" not in io.err

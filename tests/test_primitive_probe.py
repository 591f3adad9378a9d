"""experiments.primitive_probe on a committed record that keeps its critics (the H100 Lift
control of session 28: 100 % on 100 episodes, every sketch `grasp -> reach`)."""

from __future__ import annotations

import math
import os

import pytest

from experiments import primitive_probe

LIFT_RECORD = os.path.join(
  os.path.dirname(__file__), "..", "docs", "data", "h100-2026-12-21", "cleanup-scale",
  "lift-imp-hrl-s0-massive",
)  # fmt: skip


# The record trained at the bonus (w = 0.3, before the tax became the default,
# checkpoint.LEGACY_ENV_VALUES); the probe scores its calls under today's tax (w 0.1 on placed
# calls) through ``env_overrides``: one compiled env for the whole module (each coupling is an
# env of its own, ~110 s of compile here).
TAX = {"coupling_tax": True, "coupling_tax_weight": 0.1}


@pytest.fixture(scope="module")
def lift_probe():
  return primitive_probe.probe(
    LIFT_RECORD, prefix_calls=0, num_envs=2, seed=12345, env_overrides=TAX
  )


def test_probe_runs_the_policys_own_calls_and_the_script(lift_probe):
  assert lift_probe["env_overrides"] == TAX
  rows = {r["candidate"]: r for r in lift_probe["candidates"]}
  # One row per primitive with the policy's probability, then the task script's calls.
  policy = [r for r in lift_probe["candidates"] if r["candidate"].startswith("policy ")]
  assert len(policy) == 5
  assert sum(r["prob"] for r in policy) == pytest.approx(1.0, abs=1e-5)
  assert "script 0 grasp" in rows and "prob" not in rows["script 0 grasp"]
  # The record's policy opens with a grasp that holds the cube (its eval: 100 %, grasp first);
  # the probe must hand the env that head's parameters for the row to show it.
  assert rows["policy grasp"]["prob"] > 0.5
  assert rows["policy grasp"]["stages_after"]["grasped"] == 1.0
  assert rows["script 0 grasp"]["stages_after"]["grasped"] == 1.0
  # Nothing is grasped at a fresh reset, and an open gripper holds nothing.
  assert lift_probe["stages_at_decision"]["grasped"] == 0.0
  assert rows["policy open"]["stages_after"]["grasped"] == 0.0
  # Each call's initial stiffness: the script's constant for its grasp (impjax.scripted: K_max on
  # x, y, z, 150 on yaw), the same K on every candidate that takes the policy's own head.
  assert rows["script 0 grasp"]["stiffness"] == pytest.approx([300.0, 300.0, 300.0, 150.0])
  assert rows["script 0 grasp, policy's stiffness"]["stiffness"] == pytest.approx(
    rows["policy grasp"]["stiffness"]
  )
  table = primitive_probe.format_table(lift_probe)
  assert table.count("\n") == len(rows) + 1 and "| policy grasp |" in table


def test_probe_scores_the_calls_under_the_coupling_it_is_given(lift_probe):
  """The affordance term -15 (1 - a) under the tax: the scripted grasp, placed on the cube
  inside MAPLE's box at K (300, 300, 300, 150), pays 15 * 0.1 (1 - a_K) a_pos with a_pos in
  (0, 1]; under the record's own bonus it would earn 15 * 0.3 a_K a_pos > 0 instead. The open
  gripper has no keypoint and pays the unscored price 15 w (1 - a_K) <= 15 * 0.3 tanh(1)."""
  rows = {r["candidate"]: r for r in lift_probe["candidates"]}
  k_hat = ((300 - 10) / 290 * 3 + (150 - 10) / 290) / 4
  a_k = 1 - math.tanh(k_hat)
  grasp = rows["script 0 grasp"]["affordance_term"]
  assert -15 * 0.1 * (1 - a_k) - 1e-5 <= grasp < 0.0
  assert -15 * 0.3 * math.tanh(1.0) - 1e-5 <= rows["policy open"]["affordance_term"] <= 0.0
  # The reward is the task part plus that term; a held cube earns a positive task part.
  assert rows["script 0 grasp"]["reward"] - grasp > 0.0


def test_probe_says_in_one_line_which_env_setting_it_cannot_use():
  for overrides, message in (
    ({"coupling_tx": True}, "--env: unknown env option 'coupling_tx'"),
    ({"coupling_tax": True, "coupling_unscored_bonus": True}, "--env: coupling_unscored_bonus"),
  ):
    with pytest.raises(SystemExit, match=message):
      primitive_probe.probe(LIFT_RECORD, 0, num_envs=1, seed=0, env_overrides=overrides)


def test_probe_rejects_a_script_call_the_task_does_not_have():
  with pytest.raises(SystemExit, match=r"calls 0\.\.2, got \[5\]"):
    primitive_probe.probe(LIFT_RECORD, prefix_calls=0, num_envs=1, seed=0, script_calls=(5,))


def test_probe_cli_says_in_one_line_what_is_wrong_with_its_input(tmp_path, capsys):
  for argv, message in (
    ([str(tmp_path / "nowhere")], "no run folder"),
    ([str(tmp_path)], "not a run folder"),
    ([LIFT_RECORD, "--script-calls", "0,x"], "comma-separated integers"),
    ([LIFT_RECORD, "--prefix-calls", "-1"], "--prefix-calls must be >= 0"),
    ([LIFT_RECORD, "--env", "coupling"], "is not KEY=VALUE"),
  ):
    with pytest.raises(SystemExit) as e:
      primitive_probe.main(argv)
    assert e.value.code == 2 and message in capsys.readouterr().err, argv

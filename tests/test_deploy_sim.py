"""The exported runtime in closed loop with MuJoCo C (impjax/deploy_sim.py): no MJX."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from impjax import cli, deploy_sim, export

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
# Trained runs committed by the learning suite of today's `cpu` preset (config.json, the final
# policy params/, eval.json: `impjax eval` in MJX on 100 episodes), so the closed-loop check runs
# everywhere, CI included.
SUITE_RECORDS = os.path.join(ROOT, "docs", "data", "learning-suite-ln")
# A Lift record trained with the primitives in the table frame (the runtime offsets them by
# RobotState.table_z; the -ln records above trained in the world frame) and MAPLE's grasp range,
# not today's default: the runtime must take both from the export.
MAPLE_GRASP_RANGE_RECORDS = os.path.join(ROOT, "docs", "data", "cpu-2026-12-18", "grasp-drops")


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


def test_the_scene_randomises_the_table_the_cube_rests_on(tmp_path):
  """Each reset's table height reaches the physics, not only RobotState.table_z: the cube
  settles at table_z + its half size on every draw. (MuJoCo C copies a plane at its body's
  origin at compile time unless frame writes are allowed; the cube then sat at 0.82 m on every
  table, and a policy trained in the table frame failed on the high tables.)"""
  import sys

  import mujoco

  from envs_mjx.lift import CUBE_HALF
  from impjax.runtime import format

  sys.path.insert(0, os.path.dirname(__file__))
  from test_runtime import _random_policy

  cfg, _, params = _random_policy("lift")
  export.export_policy(str(tmp_path), "lift", cfg, params)
  scene = deploy_sim.Scene("lift", format.read_meta(str(tmp_path)), seed=3)
  tables, rests = [], []
  for _ in range(4):
    scene.reset()
    for _ in range(100):  # 0.5 s: the cube settles
      mujoco.mj_step(scene.m, scene.d)
    tables.append(scene.table_z)
    rests.append(scene.d.xpos[scene.m.body("cube").id][2])
  assert np.ptp(tables) > 0.01
  np.testing.assert_allclose(np.array(rests) - np.array(tables), CUBE_HALF, atol=2e-3)


@pytest.mark.parametrize(
  "records, run",
  [
    (SUITE_RECORDS, "door-imp-hrl-s0"),  # the world frame
    # Table frame, MAPLE's grasp range. (A second table-frame Lift record, learning-suite-tf's,
    # at today's default range, covered nothing this one does not, for 75 s of CI.)
    (MAPLE_GRASP_RANGE_RECORDS, "maple-range-lift-imp-hrl-s0"),
  ],
)
def test_closed_loop_trained_policy_matches_mjx_eval(tmp_path, records, run):
  """A trained IMP-HRL policy, exported and run by the numpy runtime in MuJoCo C for 40
  episodes, succeeds within 10 points of its MJX evaluation (the record's eval.json, 100
  episodes). 40, not 20: one episode is then 2.5 points, so a platform's float differences
  flipping one episode cannot decide the check."""
  record = os.path.join(records, run)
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


def test_numpy_impedance_law_matches_the_jax_law():
  """deploy_sim's numpy law (rearranged for numpy's per-call cost) gives the torques of
  impjax.control.impedance.operational_space_torque on random arm states: SPD inertias,
  random Jacobians, setpoints off by up to 10 cm / 0.3 rad, per-axis stiffness."""
  import jax.numpy as jnp

  from impjax.control import impedance
  from impjax.runtime import Command
  from impjax.runtime import control as np_control

  rng = np.random.default_rng(3)
  law = deploy_sim.LawConstants(
    nullspace_kp=10.0, home_qpos=rng.uniform(-1, 1, 7), torque_limit=np.full(7, 1e6)
  )
  for _ in range(5):
    a = rng.normal(size=(7, 7))
    mass = a @ a.T / 7 + 0.3 * np.eye(7)
    jacp, jacr = rng.normal(size=(3, 7)), rng.normal(size=(3, 7))
    rot = np_control.yaw_rotation(rng.uniform(-np.pi, np.pi))
    target_rot = np_control.yaw_rotation(rng.uniform(-0.3, 0.3)) @ rot
    s = {
      "jacp": jacp, "jacr": jacr, "mass": mass, "bias": rng.normal(size=7),
      "q": rng.uniform(-1, 1, 7), "qvel": rng.normal(size=7),
      "pos": rng.normal(size=3), "rot": rot,
    }  # fmt: skip
    k6 = rng.uniform(20, 300, 6)
    cmd = Command(
      setpoint_pos=s["pos"] + rng.uniform(-0.1, 0.1, 3), setpoint_yaw=0.0,
      setpoint_rot=target_rot, stiffness=k6[[0, 1, 2, 5]], stiffness_6d=k6,
      damping_6d=np_control.critical_damping(k6), gripper=0.0, finger_target=0.0,
      primitive="reach", primitive_index=0, params=np.zeros(4), new_primitive=False,
      primitive_done=False, episode_over=False, step=0, observation=np.zeros(1),
    )  # fmt: skip
    tau = deploy_sim.impedance_torque(s, cmd, law)
    ref = impedance.operational_space_torque(
      jacp=jnp.asarray(jacp), jacr=jnp.asarray(jacr), mass_matrix=jnp.asarray(mass),
      bias=jnp.asarray(s["bias"]), q=jnp.asarray(s["q"]), qvel=jnp.asarray(s["qvel"]),
      pos=jnp.asarray(s["pos"]), rot=jnp.asarray(rot), target_pos=jnp.asarray(cmd.setpoint_pos),
      target_rot=jnp.asarray(target_rot), stiffness_pos=jnp.asarray(k6[:3]),
      stiffness_rot=jnp.asarray(k6[3:]), damping_ratio=1.0, posture=jnp.asarray(law.home_qpos),
      nullspace_kp=law.nullspace_kp, torque_limit=jnp.asarray(law.torque_limit), inverse="lapack",
    )  # fmt: skip
    ref = np.asarray(ref, float)
    # float32 JAX against float64 numpy: agreement to a few 1e-5 of the torque's size.
    np.testing.assert_allclose(tau, ref, rtol=0, atol=5e-5 * np.max(np.abs(ref)) + 1e-6)

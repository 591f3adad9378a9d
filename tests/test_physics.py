"""MJX physics and the impedance controller against MuJoCo C on the same model.

Expectations are independent of MJX: MuJoCo C computes kinematics and steps the dynamics; the
C-side rollout re-implements the env's setpoint and adaptive-stiffness logic in numpy and only
shares the pure torque law ``operational_space_torque`` (tested by hand in test_controller.py).
"""

from __future__ import annotations

import os

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx

from envs_mjx.base import ASSET_DIR
from envs_mjx.panda import FINGER_OPEN, HOME_QPOS, TORQUE_LIMIT
from impjax.control import operational_space_torque, yaw_rotation

LIFT_XML = os.path.join(ASSET_DIR, "lift.xml")
NUM_CONFIGS = 20
ROLLOUT_STEPS = 100
# Reach goal (m) inside Lift's reach bounds and clear of the table: the rollout is contact-free,
# so it compares the arm dynamics and the controller, not the contact solver.
REACH_GOAL = np.array([0.05, 0.10, 0.90])
REACH_STIFFNESS = np.array([-0.5, 0.0, 0.5, -0.8])  # normalised -> K = 82.5, 155, 227.5, 39
# float32 MJX against float64 C over 10 s of simulated time. The closed loop contracts errors
# (critically damped impedance around a setpoint each side computes from its own state), so
# float32 rounding does not grow: measured 1 um EE and 0.02 1/s^2 K deviation. The tolerances
# leave ~100x / 10x margin and still catch real mismatches: a damping ratio of 0.95 instead
# of 1 on the C side gives 3.1 mm and 1.2 1/s^2; a controller lagging a substep, > 10 cm.
EE_TOL_M = 1e-4
STIFFNESS_ATOL = 0.2


def test_lift_mjcf_loads_in_c_and_mjx():
  m = mujoco.MjModel.from_xml_path(LIFT_XML)
  assert m.nu == 9 and m.njnt == 10  # 7 arm hinges + 2 finger slides + the cube's free joint
  assert mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "grip_site") >= 0
  d = mujoco.MjData(m)
  mujoco.mj_forward(m, d)
  assert np.all(np.isfinite(d.site_xpos))
  # MJX accepts it (its forward pass is exercised, jitted, by the kinematics test below).
  mx = mjx.put_model(m)
  assert mx.nq == m.nq and mx.nv == m.nv and mx.nu == m.nu


def test_ee_pose_matches_mujoco_c_kinematics():
  m = mujoco.MjModel.from_xml_path(LIFT_XML)
  mx = mjx.put_model(m)
  site = m.site("grip_site").id
  rng = np.random.default_rng(0)
  lo, hi = m.jnt_range[:, 0], m.jnt_range[:, 1]
  qposes = np.tile(m.qpos0, (NUM_CONFIGS, 1))
  for j in range(m.njnt):
    if m.jnt_limited[j] and m.jnt_type[j] != mujoco.mjtJoint.mjJNT_FREE:
      qposes[:, m.jnt_qposadr[j]] = rng.uniform(lo[j], hi[j], NUM_CONFIGS)

  @jax.jit
  @jax.vmap
  def ee(qpos):
    d = mjx.kinematics(mx, mjx.make_data(mx).replace(qpos=qpos))
    return d.site_xpos[site], d.site_xmat[site]

  pos_mjx, mat_mjx = jax.device_get(ee(jnp.asarray(qposes, jnp.float32)))
  d = mujoco.MjData(m)
  for i, q in enumerate(qposes):
    d.qpos[:] = q
    mujoco.mj_kinematics(m, d)
    np.testing.assert_allclose(pos_mjx[i], d.site_xpos[site], atol=1e-4)
    np.testing.assert_allclose(mat_mjx[i].reshape(9), d.site_xmat[site], atol=1e-4)
  # The configurations really move the EE around (not one repeated pose).
  assert np.ptp(pos_mjx, axis=0).min() > 0.2


def _reach_action(env) -> np.ndarray:
  lo, hi = (np.asarray(b) for b in env.config.primitives.xyz_bounds)
  a = np.zeros(env.action_size, np.float32)
  a[0] = 1.0
  a[1:4] = 2.0 * (REACH_GOAL - lo) / (hi - lo) - 1.0
  a[4:8] = REACH_STIFFNESS
  return a


@pytest.fixture(scope="module")
def mjx_reach_rollout(physics_reach_env):
  """100 control steps of the MJX env; returns the reset state and per-step EE/K/setpoints."""
  env = physics_reach_env
  action = jnp.asarray(_reach_action(env))

  @jax.jit
  def run(rng):
    s0 = env.reset(rng)

    def body(s, _):
      s = env.control_step(s, action)
      pos, _ = env.ee_pose(s.data)
      return s, (pos, s.info["stiffness"], s.info["setpoint"], s.info["energy"])

    _, traj = jax.lax.scan(body, s0, None, length=ROLLOUT_STEPS)
    return s0, traj

  s0, traj = run(jax.random.PRNGKey(3))
  return jax.device_get(s0), jax.device_get(traj)


def _table_offset(s0) -> np.ndarray:
  """The primitives' frame origin of the "table" frame: the reset's table height offset."""
  return np.array([0.0, 0.0, float(s0.info["table_dz"])])


def _c_reach_rollout(env, s0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
  """The same primitive in MuJoCo C: mj_step1, torque law on C arrays, mj_step2."""
  cfg, ctrl = env.config, env.config.controller
  # A fresh C model with the env's options and the MJX reset's domain-randomisation draw (no
  # contacts happen here, but keep the models equal).
  m = mujoco.MjModel.from_xml_path(LIFT_XML)
  m.opt.timestep, m.opt.iterations, m.opt.ls_iterations = (
    cfg.sim_dt,
    cfg.solver_iterations,
    cfg.ls_iterations,
  )
  table = [m.geom("table_top").id, m.geom("table_body").id]
  m.geom_pos[table, 2] += float(s0.info["table_dz"])
  m.geom_friction[m.geom("table_top").id, 0] = float(s0.info["table_friction"])
  d = mujoco.MjData(m)
  d.qpos[:] = np.asarray(s0.data.qpos, np.float64)
  names = [m.actuator(i).name for i in range(m.nu)]
  arm_act = [names.index(f"tau{i}") for i in range(1, 8)]
  finger_act = [i for i, n in enumerate(names) if n.startswith("finger")]
  arm_dof = [m.joint(f"joint{i}").dofadr[0] for i in range(1, 8)]
  arm_qpos = [m.joint(f"joint{i}").qposadr[0] for i in range(1, 8)]
  site = m.site("grip_site").id
  d.ctrl[finger_act] = FINGER_OPEN
  mujoco.mj_forward(m, d)

  torque_fn = jax.jit(operational_space_torque, static_argnames=("damping_ratio", "nullspace_kp"))
  jacp, jacr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
  full_m = np.zeros((m.nv, m.nv))

  def ee():
    rot = d.site_xmat[site].reshape(3, 3)
    return d.site_xpos[site].copy(), rot.copy(), np.arctan2(rot[1, 0], rot[0, 0])

  wrap = lambda a: np.arctan2(np.sin(a), np.cos(a))
  # Latch on the first control step: K from the parameters, setpoint at the current pose.
  k = ctrl.k_min + (ctrl.k_max - ctrl.k_min) * (REACH_STIFFNESS + 1.0) / 2.0
  setpoint, _, start_yaw = ee()
  setpoint_yaw = start_yaw
  lim = cfg.primitives.position_limits
  # The goal is in the primitives' frame, which rises with the table ("table" frame).
  waypoint = np.clip(REACH_GOAL, lim[0], lim[1]) + _table_offset(s0)
  ee_traj, k_traj, sp_traj = [], [], []
  for _ in range(ROLLOUT_STEPS):
    # Setpoint interpolation toward the waypoint (bounded step), yaw held at the start yaw.
    delta = waypoint - setpoint
    setpoint = setpoint + delta * min(1.0, ctrl.max_pos_step / max(np.linalg.norm(delta), 1e-9))
    dyaw = wrap(start_yaw - setpoint_yaw)
    setpoint_yaw = setpoint_yaw + np.clip(dyaw, -ctrl.max_yaw_step, ctrl.max_yaw_step)
    target_rot = np.asarray(yaw_rotation(setpoint_yaw))
    energy = 0.0
    for _ in range(env.n_substeps):
      mujoco.mj_step1(m, d)
      mujoco.mj_jacSite(m, d, jacp, jacr, site)
      mujoco.mj_fullM(m, d, full_m)
      pos, rot, _ = ee()
      tau = torque_fn(
        jacp=jacp[:, arm_dof],
        jacr=jacr[:, arm_dof],
        mass_matrix=full_m[np.ix_(arm_dof, arm_dof)],
        bias=d.qfrc_bias[arm_dof],
        q=d.qpos[arm_qpos],
        qvel=d.qvel[arm_dof],
        pos=pos,
        rot=rot,
        target_pos=setpoint,
        target_rot=target_rot,
        stiffness_pos=k[:3],
        stiffness_rot=np.array([ctrl.k_roll_pitch, ctrl.k_roll_pitch, k[3]]),
        damping_ratio=ctrl.damping_ratio,
        posture=HOME_QPOS,
        nullspace_kp=ctrl.nullspace_kp,
        torque_limit=TORQUE_LIMIT,
      )
      tau = np.asarray(tau, np.float64)
      d.ctrl[arm_act] = tau
      d.ctrl[finger_act] = FINGER_OPEN  # reach holds the gripper open
      mujoco.mj_step2(m, d)
      energy += np.sum(np.abs(tau * d.qvel[arm_dof])) * cfg.sim_dt
    pos, _, yaw = ee()
    error = np.concatenate([setpoint - pos, [wrap(setpoint_yaw - yaw)]])
    k = np.clip(
      k + cfg.control_dt * (ctrl.beta * np.abs(error) - ctrl.gamma * energy),
      ctrl.k_min,
      ctrl.k_max,
    )
    ee_traj.append(pos)
    k_traj.append(k.copy())
    sp_traj.append(setpoint.copy())
  return np.array(ee_traj), np.array(k_traj), np.array(sp_traj)


def test_impedance_rollout_matches_mujoco_c(physics_reach_env, mjx_reach_rollout):
  env = physics_reach_env
  s0, (ee_mjx, k_mjx, sp_mjx, energy_mjx) = mjx_reach_rollout
  ee_c, k_c, sp_c = _c_reach_rollout(env, s0)
  dev = np.linalg.norm(ee_mjx - ee_c, axis=-1)
  print(
    f"max EE deviation MJX vs C: {dev.max() * 1e3:.4f} mm; max K deviation "
    f"{np.max(np.abs(k_mjx - k_c)):.4f} 1/s^2"
  )
  assert dev.max() < EE_TOL_M
  np.testing.assert_allclose(sp_mjx, sp_c, atol=EE_TOL_M)
  np.testing.assert_allclose(k_mjx, k_c, atol=STIFFNESS_ATOL)
  # The rollout did something worth comparing: the arm reached the goal and K adapted.
  assert np.linalg.norm(ee_c[-1] - (REACH_GOAL + _table_offset(s0))) < 0.02
  assert np.linalg.norm(ee_c[0] - ee_c[-1]) > 0.1
  assert np.max(np.abs(k_c[-1] - k_c[0])) > 1.0


def test_c_backend_matches_a_plain_c_loop(physics_reach_env):
  """envs_mjx.backend_c (callbacks inside jit/vmap/scan) == mj_step1/torque/mj_step2 in Python."""
  from envs_mjx.backend_c import CPhysics

  env = physics_reach_env
  m = env.mj_model
  cp = CPhysics(env, nthread=2)
  n, steps = 4, 2
  rng = np.random.default_rng(5)
  qpos = np.tile(m.qpos0, (n, 1))
  qpos[:, env._arm_qpos] = HOME_QPOS + rng.uniform(-0.1, 0.1, (n, 7))
  qpos[:, env._finger_qpos] = FINGER_OPEN
  ctrl0 = np.zeros((n, m.nu))
  state0 = cp.state_from_qpos_qvel(qpos, np.zeros((n, m.nv)), ctrl0)
  pos0, _ = cp.qpos_qvel(state0)
  d = mujoco.MjData(m)
  setpoint = np.zeros((n, 3), np.float32)
  for i in range(n):
    d.qpos[:] = qpos[i]
    mujoco.mj_kinematics(m, d)
    setpoint[i] = d.site_xpos[env._site] + rng.uniform(-0.05, 0.05, 3)
  yaw = rng.uniform(-0.3, 0.3, n).astype(np.float32)
  k = rng.uniform(20, 280, (n, 4)).astype(np.float32)
  grip = np.full(n, FINGER_OPEN, np.float32)

  @jax.jit
  def run(s):
    def body(s, _):
      s, energy, fmax = jax.vmap(cp.control_substeps)(s, setpoint, yaw, k, grip)
      return s, (energy, fmax)

    return jax.lax.scan(body, s, None, length=steps)

  state, (energy, fmax) = run(jnp.asarray(state0))
  got_qpos, got_qvel = cp.qpos_qvel(np.asarray(state))

  torque_fn = jax.jit(lambda s, sp, y, kk: cp.torque(s, sp, y, kk))
  jacp, jacr, full = np.zeros((3, m.nv)), np.zeros((3, m.nv)), np.zeros((m.nv, m.nv))
  dof = env._arm_dof
  for i in range(n):
    mujoco.mj_resetData(m, d)
    d.qpos[:] = qpos[i]
    mujoco.mj_forward(m, d)
    for _ in range(steps):
      e_sum = 0.0  # energy of the last control step
      for _ in range(env.n_substeps):
        mujoco.mj_step1(m, d)
        mujoco.mj_jacSite(m, d, jacp, jacr, env._site)
        mujoco.mj_fullM(m, d, full)
        readout = dict(
          pos=d.site_xpos[env._site],
          rot=d.site_xmat[env._site].reshape(3, 3),
          jacp=jacp[:, dof],
          jacr=jacr[:, dof],
          mass=full[np.ix_(dof, dof)],
          bias=d.qfrc_bias[dof],
          q=d.qpos[env._arm_qpos],
          qvel=d.qvel[dof],
        )
        readout = {key: jnp.asarray(v, jnp.float32) for key, v in readout.items()}
        tau = np.asarray(torque_fn(readout, setpoint[i], yaw[i], k[i]), np.float64)
        d.ctrl[env._arm_act] = tau
        d.ctrl[env._finger_act] = FINGER_OPEN
        mujoco.mj_step2(m, d)
        e_sum += np.sum(np.abs(tau * d.qvel[dof])) * env.config.sim_dt
    np.testing.assert_allclose(got_qpos[i], d.qpos, atol=1e-6)
    np.testing.assert_allclose(got_qvel[i], d.qvel, atol=1e-4)
    np.testing.assert_allclose(energy[-1, i], e_sum, rtol=1e-3)
  assert np.all(np.asarray(fmax) == 0.0)  # the arm stays clear of the table
  assert np.abs(got_qpos - pos0).max() > 1e-3  # and it did move


def test_recorded_controls_replay_through_mjx_step(physics_reach_env):
  """`control_step(record_ctrl=True)` returns every substep's controls; replaying them open
  loop through plain `mjx.step` gives the same trajectory (what `impjax bench` times as the
  controller-free baseline), so the controller runs on the state `mjx.step` itself would see."""
  import envs_mjx

  env = physics_reach_env
  action = jnp.asarray(_reach_action(env))
  steps = 6

  @jax.jit
  def run(rng):
    s0 = env.reset(rng)

    def body(s, _):
      s, ctrls = env.control_step(s, action, record_ctrl=True)
      return s, (ctrls, s.data.qpos)

    _, (ctrls, qpos) = jax.lax.scan(body, s0, None, length=steps)
    m = env.randomized_model(s0.info)
    replay = lambda d, c: (mjx.step(m, d.replace(ctrl=c)), None)  # noqa: E731
    d, _ = jax.lax.scan(replay, s0.data, ctrls.reshape((-1, ctrls.shape[-1])))
    return ctrls, qpos[-1], d.qpos

  ctrls, qpos_env, qpos_replay = jax.device_get(run(jax.random.PRNGKey(3)))
  assert ctrls.shape == (steps, env.n_substeps, env.mj_model.nu)
  # The controller did work: arm torques change from substep to substep.
  assert np.abs(np.diff(ctrls[..., env._arm_act], axis=1)).max() > 0.1
  np.testing.assert_allclose(qpos_replay, qpos_env, atol=2e-5)
  with pytest.raises(ValueError, match="MJX backend"):
    envs_mjx.make("lift", backend="c").control_step(None, action, record_ctrl=True)

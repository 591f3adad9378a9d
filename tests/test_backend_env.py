"""The env's ``backend='c'`` option: control_step physics in MuJoCo C (``envs_mjx.backend_c``).

Checks that the C path gives the MJX path's free-space motion and adaptive stiffness, that a
scripted Lift succeeds through the ``mjx.forward`` readout (obs, reward, contacts), that the
per-env randomised model and Door's latch (``eq_active``) reach the C callbacks, and that a
batch's results do not depend on its order. MJX compiles slowly on CPU: each env config's
reset and control step are compiled once per module (fixtures) for a small batch.
"""

from __future__ import annotations

import copy

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from conftest import PHYSICS_REACH_OVERRIDES
from mujoco import mjx

import envs_mjx
from envs_mjx.backend_c import STATE_SPEC, CPhysics, allow_frame_writes
from envs_mjx.cleanup import CAN_HALF, JELLO_HALF
from envs_mjx.panda import FINGER_OPEN, HOME_QPOS
from impjax import scripted as S
from impjax.render import FAST_COMPILE

REACH_STEPS = 10
REACH_TARGET = np.array([0.0, 0.0, 1.0])  # ~10 cm from the reset EE (about (-0.10, 0, 1.00))
# C vs MJX on the same controller: measured max deviation over 10 control steps, 3 envs:
# EE 0.63 um, K 1.1e-4 1/s^2 (float32 MJX vs float64 C); tolerances ~5x above.
EE_TOL_M = 3e-6
K_TOL = 5e-4


def _jit_reset(env, keys):
  return jax.jit(jax.vmap(env.reset)).lower(keys).compile(FAST_COMPILE)


# ---- bad name -----------------------------------------------------------------------------------
def test_unknown_backend_lists_valid_names():
  with pytest.raises(ValueError, match=r"unknown backend 'gpu'; valid backends: mjx, c"):
    envs_mjx.make("lift", backend="gpu")


# ---- Lift: free-space reach, C vs MJX --------------------------------------------------------
def _reach_rollout(env, keys):
  action = jnp.asarray(S.encode(env, "reach_osc", np.tile(REACH_TARGET, (len(keys), 1)),
                                (150.0,) * 4, len(keys)))  # fmt: skip

  @jax.jit
  def run(keys):
    s0 = jax.vmap(env.reset)(keys)

    def body(s, _):
      s = jax.vmap(env.control_step)(s, action)
      return s, (s.data.site_xpos[:, env._site], s.info["stiffness"], s.info["energy"])

    _, traj = jax.lax.scan(body, s0, None, length=REACH_STEPS)
    return s0.data.site_xpos[:, env._site], traj

  return jax.device_get(run(keys))


@pytest.fixture(scope="module")
def reach_rollouts(physics_reach_env):
  keys = jax.random.split(jax.random.PRNGKey(11), 3)
  env_c = envs_mjx.make("lift", backend="c", **PHYSICS_REACH_OVERRIDES)
  return _reach_rollout(physics_reach_env, keys), _reach_rollout(env_c, keys)


def test_lift_reach_c_matches_mjx(reach_rollouts):
  """Reach (K = 150, target ~10 cm away) for 10 control steps from the same resets.

  Measured: max EE deviation 0.63 um, max stiffness deviation 1.1e-4 1/s^2; tolerances
  ``EE_TOL_M`` = 3 um, ``K_TOL`` = 5e-4 1/s^2. (The C readout mirrors MJX's one-substep
  kinematics lag; a forward of the final qpos instead gave 1.75 mm and 0.5 1/s^2.)
  """
  (ee0, (ee_m, k_m, e_m)), (ee0_c, (ee_c, k_c, e_c)) = reach_rollouts
  # Same reset: one MJX forward in two programs (1 ulp apart when XLA compiles at level 0).
  np.testing.assert_allclose(ee0, ee0_c, rtol=0, atol=1e-6)
  dev = np.linalg.norm(ee_m - ee_c, axis=-1).max()
  k_dev = np.abs(k_m - k_c).max()
  print(f"C vs MJX: max EE deviation {dev * 1e3:.4f} mm, max K deviation {k_dev:.4f} 1/s^2")
  assert dev < EE_TOL_M
  assert k_dev < K_TOL
  np.testing.assert_allclose(e_c, e_m, rtol=1e-4, atol=1e-6)
  # The comparison covers real motion and adaptation.
  assert np.linalg.norm(ee_c[-1] - ee0, axis=-1).min() > 0.05
  assert np.abs(k_c[-1] - 150.0).max() > 1.0


# ---- Lift: scripted grasp and lift in C ------------------------------------------------------
def test_lift_c_scripted_grasp_lifts_the_cube():
  """Grasp -> reach up (impjax.scripted.lift_script) succeeds on randomised resets."""
  env = envs_mjx.make("lift", backend="c")
  keys = jax.random.split(jax.random.PRNGKey(5), 3)
  states = _jit_reset(env, keys)(keys)
  control = jax.jit(jax.vmap(env.control_step))
  states = S.rollout_control(env, states, S.ScriptPolicy(env, S.lift_script(env)), control)
  success = S._np(states.metrics["success"])
  assert np.all(success == 1.0), success
  assert np.all(S._np(states.metrics["unstable"]) == 0.0)
  assert np.all(np.isfinite(S._np(states.obs)))
  # The readout saw the grasp: both pads on the cube (reward above the reach-only maximum).
  assert np.all(S._np(jax.vmap(env.grasped)(states.data)) == 1.0)


# ---- Cleanup: per-env model randomisation and batch order ------------------------------------
@pytest.fixture(scope="module")
def cleanup_c():
  env = envs_mjx.make("cleanup", backend="c")
  keys = jax.random.split(jax.random.PRNGKey(2), 4)
  initial = _jit_reset(env, keys)(keys)
  return env, initial, jax.jit(jax.vmap(env.control_step))


def _c_forward(env, state, i: int) -> mujoco.MjData:
  """Env ``i``'s C state in a MuJoCo C model carrying its randomised fields, after mj_forward."""
  m = copy.deepcopy(env.mj_model)
  allow_frame_writes(m, env.randomized_model_fields)
  rand = jax.vmap(env.randomized_model)(state.info)
  for f in env.randomized_model_fields:
    getattr(m, f)[...] = np.asarray(getattr(rand, f)[i], np.float64)
  d = mujoco.MjData(m)
  raw = np.ascontiguousarray(S._np(state.info["c_state"][i])).view(np.float64)
  mujoco.mj_setState(m, d, raw, STATE_SPEC)
  mujoco.mj_forward(m, d)
  return d


def test_cleanup_c_randomised_model_reaches_c(cleanup_c):
  """Envs with different table heights: the objects rest on their own table in C, and C's
  kinematics of the C state (with the env's randomised fields) equal mjx.forward's of the same
  qpos (EE, objects, table and bin geoms, target site; within 2e-5 m)."""
  env, states, control = cleanup_c
  dz = S._np(states.info["table_dz"])
  assert dz.max() - dz.min() > 0.01, dz  # the batch spans distinct table heights
  b = dz.shape[0]
  hold = jnp.asarray(S.encode(env, "atomic", np.zeros((b, 3)), (150.0,) * 4, b))
  for _ in range(5):
    states = control(states, hold)
  table_z = S._np(states.info["table_z"])
  can = S._np(states.data.xpos[:, env._can_body])
  jello = S._np(states.data.xpos[:, env._jello_body])
  # Without the per-env table in C the objects would sink or drop by |dz| (up to 2 cm).
  np.testing.assert_allclose(can[:, 2] - table_z, CAN_HALF[2], atol=2e-3)
  np.testing.assert_allclose(jello[:, 2] - table_z, JELLO_HALF[2], atol=2e-3)
  # mjx.forward of the final qpos (the env's data holds the last substep's start kinematics).
  fwd = jax.jit(jax.vmap(lambda s: mjx.forward(env.randomized_model(s.info), s.data)))
  want = fwd(states)
  for i in range(b):
    d = _c_forward(env, states, i)
    for got, ref in (
      (d.site_xpos, want.site_xpos[i]),  # EE and the (raised) target marker
      (d.xpos, want.xpos[i]),
      (d.geom_xpos, want.geom_xpos[i]),  # table top, bin walls
    ):
      np.testing.assert_allclose(got, S._np(ref), atol=2e-5)


def test_cleanup_c_batch_order_independent(cleanup_c):
  """Permuting the batch permutes the results, bit for bit (no warmstart or model leak)."""
  env, states, control = cleanup_c
  b = states.obs.shape[0]
  perm = np.array([2, 0, 3, 1])
  actions = jax.random.uniform(
    jax.random.PRNGKey(9), (3, b, env.action_size), minval=-1.0, maxval=1.0
  )
  take = lambda tree, p: jax.tree.map(lambda x: x[p], tree)
  a, p = states, take(states, perm)
  for act in actions:
    a, p = control(a, act), control(p, act[perm])
  np.testing.assert_array_equal(S._np(a.info["c_state"])[perm], S._np(p.info["c_state"]))
  np.testing.assert_array_equal(S._np(a.obs)[perm], S._np(p.obs))
  np.testing.assert_array_equal(S._np(a.reward)[perm], S._np(p.reward))


# ---- Door: eq_active (the latch) reaches C ---------------------------------------------------
def test_door_latch_reaches_c():
  """Two envs, door swinging open at 2 rad/s: latched (eq_active on) it stays shut in C."""
  env = envs_mjx.make("door")
  cp = CPhysics(env, model_fields=env.randomized_model_fields)
  m = env.mj_model
  qpos = np.tile(m.qpos0, (2, 1))
  qpos[:, env._arm_qpos] = HOME_QPOS
  qpos[:, env._finger_qpos] = FINGER_OPEN
  qvel = np.zeros((2, m.nv))
  qvel[:, m.joint("door_hinge").dofadr[0]] = 2.0
  state = jnp.asarray(cp.state_from_qpos_qvel(qpos, qvel, np.zeros((2, m.nu))))
  eq = np.zeros((2, m.neq), np.uint8)
  eq[0, env._latch_eq] = 1
  fields = {f: jnp.tile(jnp.asarray(getattr(m, f), jnp.float32), (2, 1, 1))
            for f in env.randomized_model_fields}  # fmt: skip
  d = mujoco.MjData(m)
  d.qpos[:] = qpos[0]
  mujoco.mj_kinematics(m, d)
  setpoint = np.tile(d.site_xpos[env._site], (2, 1)).astype(np.float32)

  run = jax.jit(jax.vmap(cp.env_substeps))
  out = run(state, setpoint, jnp.zeros(2), jnp.full((2, 4), 150.0), jnp.full(2, FINGER_OPEN),
            jnp.zeros(2), jnp.asarray(eq), fields)  # fmt: skip
  hinge = S._np(out["qpos"])[:, env._hinge_q]
  assert abs(hinge[0]) < 0.01, hinge
  assert hinge[1] > 0.05, hinge

"""Impedance law and adaptive stiffness against hand-computed values and a numpy reference."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from impjax.control import (
  ControllerConfig,
  adaptive_stiffness_step,
  consumed_energy,
  critical_damping,
  interpolate_setpoint,
  operational_space_torque,
  orientation_error,
)

BIG = np.full(7, 1e6)  # torque limit that never binds


def _torque(**kw) -> np.ndarray:
  kw.setdefault("torque_limit", BIG)
  kw.setdefault("damping_ratio", 1.0)
  kw = {k: v if isinstance(v, (float, str)) else jnp.asarray(v, jnp.float32) for k, v in kw.items()}
  return np.asarray(operational_space_torque(**kw), np.float64)


def _rot_z(theta: float) -> np.ndarray:
  c, s = np.cos(theta), np.sin(theta)
  return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def test_critical_damping_is_two_zeta_sqrt_k():
  k = jnp.array([0.0, 4.0, 100.0, 300.0])
  np.testing.assert_allclose(critical_damping(k), [0.0, 4.0, 20.0, 2 * np.sqrt(300.0)], rtol=1e-6)
  np.testing.assert_allclose(critical_damping(k, 0.5), [0.0, 2.0, 10.0, np.sqrt(300.0)], rtol=1e-6)


def test_orientation_error_of_a_yaw_offset_is_sin_theta_about_z():
  # Columns of R_z(theta) crossed with the identity's: e_x x (c, s, 0) = e_y x (-s, c, 0) = s e_z.
  theta = 0.3
  err = orientation_error(jnp.asarray(_rot_z(theta), jnp.float32), jnp.eye(3))
  np.testing.assert_allclose(err, [0.0, 0.0, np.sin(theta)], atol=1e-6)


def test_torque_hand_computed_identity_case():
  """M = I, J = [I6 | 0]: Lambda = I, the nullspace is joint 7 alone.

  tau_i = K_i e_i - 2 sqrt(K_i) xdot_i + bias_i (i < 6) and, for joint 7,
  tau_7 = bias_7 + kp (q0_7 - q_7) - 2 sqrt(kp) qd_7.
  """
  jac = np.hstack([np.eye(6), np.zeros((6, 1))])
  qvel = np.array([0.1, -0.2, 0.0, 0.05, 0.0, 0.0, 0.3])
  q = np.array([0.0, 0.1, 0.0, -1.0, 0.0, 1.0, 0.2])
  posture = np.array([0.0, 0.0, 0.0, -1.5, 0.0, 1.5, 0.8])
  bias = np.array([1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0])
  k_pos, k_rot = np.array([100.0, 25.0, 4.0]), np.array([9.0, 16.0, 64.0])
  theta = 0.2
  tau = _torque(
    jacp=jac[:3],
    jacr=jac[3:],
    mass_matrix=np.eye(7),
    bias=bias,
    q=q,
    qvel=qvel,
    pos=np.array([0.5, 0.0, 1.0]),
    rot=np.eye(3),
    target_pos=np.array([0.52, -0.01, 1.0]),
    target_rot=_rot_z(theta),
    stiffness_pos=k_pos,
    stiffness_rot=k_rot,
    posture=posture,
    nullspace_kp=16.0,
  )
  expected = np.array(
    [
      100.0 * 0.02 - 20.0 * 0.1 + 1.0,  # = 1.0
      25.0 * -0.01 - 10.0 * -0.2 + 2.0,  # = 3.75
      4.0 * 0.0 - 4.0 * 0.0 + 3.0,
      9.0 * 0.0 - 6.0 * 0.05 + 4.0,  # = 3.7
      16.0 * 0.0 - 8.0 * 0.0 + 5.0,
      64.0 * np.sin(theta) - 16.0 * 0.0 + 6.0,
      7.0 + 16.0 * (0.8 - 0.2) - 8.0 * 0.3,  # = 14.2
    ]
  )
  np.testing.assert_allclose(tau, expected, rtol=1e-4, atol=1e-4)


def _numpy_reference(jacp, jacr, mass, bias, q, qvel, pos, rot, tpos, trot, kp, kr, zeta, q0, kn):
  """The law written out in float64 numpy, independently of the JAX code."""
  m_inv = np.linalg.inv(mass)
  jac = np.vstack([jacp, jacr])
  e_rot = 0.5 * sum(np.cross(rot[:, i], trot[:, i]) for i in range(3))
  force = kp * (tpos - pos) - 2 * zeta * np.sqrt(kp) * (jacp @ qvel)
  moment = kr * e_rot - 2 * zeta * np.sqrt(kr) * (jacr @ qvel)
  lam_p = np.linalg.inv(jacp @ m_inv @ jacp.T)
  lam_r = np.linalg.inv(jacr @ m_inv @ jacr.T)
  lam = np.linalg.inv(jac @ m_inv @ jac.T)
  null = np.eye(len(q)) - (m_inv @ jac.T @ lam) @ jac
  posture = mass @ (kn * (q0 - q) - 2 * np.sqrt(kn) * qvel)
  return jacp.T @ lam_p @ force + jacr.T @ lam_r @ moment + bias + null.T @ posture


@pytest.mark.parametrize("inverse", ["unrolled", "lapack"])
@pytest.mark.parametrize("nullspace_kp", [10.0, 0.0])
def test_torque_matches_numpy_reference_random(nullspace_kp, inverse):
  rng = np.random.default_rng(1)
  n = 7
  a = rng.normal(size=(n, n))
  mass = a @ a.T + n * np.eye(n)  # well-conditioned SPD
  jacp, jacr = rng.normal(size=(3, n)), rng.normal(size=(3, n))
  rot = _rot_z(0.4) @ np.array(
    [[1.0, 0, 0], [0, np.cos(0.1), -np.sin(0.1)], [0, np.sin(0.1), np.cos(0.1)]]
  )
  args = dict(
    jacp=jacp,
    jacr=jacr,
    mass_matrix=mass,
    bias=rng.normal(size=n),
    q=rng.normal(size=n),
    qvel=rng.normal(size=n),
    pos=rng.normal(size=3),
    rot=rot,
    target_pos=rng.normal(size=3),
    target_rot=_rot_z(-0.2),
    stiffness_pos=rng.uniform(10, 300, 3),
    stiffness_rot=rng.uniform(10, 300, 3),
    posture=rng.normal(size=n),
  )
  expected = _numpy_reference(
    args["jacp"], args["jacr"], mass, args["bias"], args["q"], args["qvel"], args["pos"], rot,
    args["target_pos"], args["target_rot"], args["stiffness_pos"], args["stiffness_rot"], 1.0,
    args["posture"], nullspace_kp,
  )  # fmt: skip
  tau = _torque(**args, nullspace_kp=nullspace_kp, inverse=inverse)
  np.testing.assert_allclose(tau, expected, rtol=2e-3, atol=2e-3 * np.abs(expected).max())
  if nullspace_kp == 0.0:
    return
  # The posture term only acts in the nullspace: it causes no task-space acceleration,
  # J M^-1 (tau(kn) - tau(0)) = 0 (dynamically consistent projection), yet it is not zero.
  tau0 = _torque(**args, nullspace_kp=0.0)
  jac = np.vstack([jacp, jacr])
  posture_part = tau - tau0
  assert np.linalg.norm(posture_part) > 1.0
  task_acc = jac @ np.linalg.solve(mass, posture_part)
  assert np.abs(task_acc).max() < 1e-3 * np.linalg.norm(np.linalg.solve(mass, posture_part))


@pytest.mark.parametrize("n", [3, 6, 7])
def test_small_spd_inverse_matches_numpy(n):
  from impjax.control.impedance import small_spd_inverse

  rng = np.random.default_rng(n)
  # Batch of SPD matrices with condition numbers up to ~1e4, as J M^-1 J^T near a singularity.
  q, _ = np.linalg.qr(rng.normal(size=(5, n, n)))
  eig = np.exp(rng.uniform(np.log(1e-2), np.log(1e2), (5, n)))
  a = np.einsum("bij,bj,bkj->bik", q, eig, q)
  inv = np.asarray(small_spd_inverse(jnp.asarray(a, jnp.float32)), np.float64)
  expected = np.linalg.inv(a)
  np.testing.assert_allclose(inv, expected, atol=2e-4 * np.abs(expected).max(axis=(1, 2)).max())
  np.testing.assert_allclose(np.einsum("bij,bjk->bik", a, inv), np.broadcast_to(np.eye(n), a.shape),
                             atol=5e-4)  # fmt: skip


def test_unknown_inverse_is_rejected():
  with pytest.raises(ValueError, match="unrolled"):
    ControllerConfig(inverse="qr")


def test_torque_clipped_at_limits():
  limit = np.array([87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0])
  jac = np.hstack([np.eye(6), np.zeros((6, 1))])
  bias = np.array([500.0, -500.0, 0.0, 1.0, 50.0, -50.0, 3.0])
  tau = _torque(
    jacp=jac[:3],
    jacr=jac[3:],
    mass_matrix=np.eye(7),
    bias=bias,
    q=np.zeros(7),
    qvel=np.zeros(7),
    pos=np.zeros(3),
    rot=np.eye(3),
    target_pos=np.zeros(3),
    target_rot=np.eye(3),
    stiffness_pos=np.full(3, 100.0),
    stiffness_rot=np.full(3, 100.0),
    posture=np.zeros(7),
    nullspace_kp=0.0,
    torque_limit=limit,
  )
  np.testing.assert_allclose(tau, [87.0, -87.0, 0.0, 1.0, 12.0, -12.0, 3.0], atol=1e-5)


# ---- adaptive law ---------------------------------------------------------------------------
ADAPT = dict(dt=0.1, k_min=10.0, k_max=300.0)


def _iterate(k0, error, energy, n, beta, gamma):
  step = jax.jit(
    lambda k: adaptive_stiffness_step(k, error, energy, beta=beta, gamma=gamma, **ADAPT)
  )
  k = jnp.asarray(k0, jnp.float32)
  out = []
  for _ in range(n):
    k = step(k)
    out.append(np.asarray(k))
  return np.array(out)


def test_adaptive_constant_inputs_give_closed_form_ramp():
  k0 = np.array([100.0, 150.0, 200.0, 50.0])
  error = jnp.array([0.05, -0.02, 0.0, -0.3])  # |eps| is used: the sign must not matter
  energy = jnp.asarray(0.4)
  beta, gamma = 1000.0, 50.0
  n = np.arange(1, 41)[:, None]
  # K_n = K0 + n dt (beta |eps| - gamma E): rates +48, +18, -2, +298 per s.
  rate = beta * np.abs(np.asarray(error)) - gamma * 0.4
  expected = np.clip(k0 + n * 0.1 * rate, 10.0, 300.0)
  got = _iterate(k0, error, energy, 40, beta, gamma)
  np.testing.assert_allclose(got, expected, rtol=1e-5, atol=1e-3)
  # The ramp really reaches the upper bound on the fast axis and stays clipped there.
  assert got[-1, 3] == 300.0 and got[:, 3].max() == 300.0


def test_adaptive_energy_term_drives_to_lower_bound():
  got = _iterate(np.full(4, 60.0), jnp.zeros(4), jnp.asarray(2.0), 12, 1000.0, 50.0)
  expected = np.clip(60.0 - np.arange(1, 13)[:, None] * 0.1 * 100.0, 10.0, 300.0)
  np.testing.assert_allclose(got, np.broadcast_to(expected, got.shape), atol=1e-4)
  assert got[-1].tolist() == [10.0] * 4


def test_adaptive_zero_gains_leave_k_unchanged():
  k0 = np.array([12.0, 150.0, 299.0, 77.0])
  got = _iterate(k0, jnp.array([0.3, -1.0, 0.5, 2.0]), jnp.asarray(5.0), 5, 0.0, 0.0)
  np.testing.assert_array_equal(got, np.broadcast_to(k0.astype(np.float32), got.shape))


def test_adaptive_broadcasts_over_a_batch():
  k = jnp.full((3, 4), 100.0)
  energy = jnp.array([0.0, 1.0, 2.0])
  out = adaptive_stiffness_step(k, jnp.zeros((3, 4)), energy, beta=1.0, gamma=10.0, **ADAPT)
  np.testing.assert_allclose(out[:, 0], [100.0, 99.0, 98.0], atol=1e-5)


def test_consumed_energy_hand_computed():
  tau = jnp.array([[2.0, -3.0, 0.5], [1.0, 1.0, 1.0]])
  qvel = jnp.array([[1.0, 2.0, -4.0], [0.0, 0.0, 0.0]])
  # |2*1| + |-3*2| + |0.5*-4| = 10 W over 0.005 s -> 0.05 J (negative power counts too).
  np.testing.assert_allclose(consumed_energy(tau, qvel, 0.005), [0.05, 0.0], rtol=1e-6)


def test_interpolation_bounded_and_reaches_waypoint():
  start = np.array([0.0, 0.0, 1.0])
  waypoint = np.array([0.3, -0.4, 1.0])  # 0.5 m away
  max_step = 0.08
  sp = jnp.asarray(start)
  direction = (waypoint - start) / 0.5
  for i in range(1, 8):
    new = np.asarray(interpolate_setpoint(sp, jnp.asarray(waypoint), max_step))
    step = np.linalg.norm(new - np.asarray(sp))
    assert step <= max_step + 1e-6
    if i <= 6:  # 6 full steps = 0.48 m
      np.testing.assert_allclose(new, start + i * max_step * direction, atol=1e-6)
    sp = jnp.asarray(new)
  # Step 7 covers the remaining 0.02 m exactly and lands on the waypoint; it then stays put.
  np.testing.assert_allclose(sp, waypoint, atol=1e-6)
  np.testing.assert_allclose(
    interpolate_setpoint(sp, jnp.asarray(waypoint), max_step), waypoint, atol=1e-7
  )

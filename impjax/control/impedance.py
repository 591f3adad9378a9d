"""Operational-space impedance control (robosuite's OSC, per-axis stiffness, critical damping).

``wrench = Lambda (K o e - D o xdot)``, ``D = 2 zeta sqrt(K)``, ``Lambda = (J M^-1 J^T)^-1``
(position and orientation decoupled as robosuite's ``uncouple_pos_ori``),
``tau = J^T wrench + bias + N^T M (kp_n (q0 - q) - kd_n qd)``, clipped to the torque limits.
Everything is a pure function of arrays so the same code runs on MJX data inside ``jit`` and on
MuJoCo C data in tests.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def critical_damping(stiffness: jax.Array, damping_ratio: float = 1.0) -> jax.Array:
  """``D = 2 zeta sqrt(K)`` (mass-normalised)."""
  return 2.0 * damping_ratio * jnp.sqrt(jnp.maximum(stiffness, 0.0))


def orientation_error(target_rot: jax.Array, rot: jax.Array) -> jax.Array:
  """Axis-angle-like error (world frame) that rotates ``rot`` toward ``target_rot``.

  robosuite's ``orientation_error``: ``0.5 * sum_i r_i x rd_i`` over the frames' columns.
  """
  return 0.5 * jnp.sum(jnp.cross(rot.T, target_rot.T), axis=0)


def yaw_rotation(yaw: jax.Array) -> jax.Array:
  """Gripper-down orientation rotated by ``yaw`` about world z (columns: x=(c,s,0), y, z=-e_z)."""
  c, s = jnp.cos(yaw), jnp.sin(yaw)
  down = jnp.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])
  rz = jnp.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
  return rz @ down


def yaw_of(rot: jax.Array) -> jax.Array:
  """Yaw of a gripper-down frame (inverse of :func:`yaw_rotation` for pure-yaw frames)."""
  return jnp.arctan2(rot[1, 0], rot[0, 0])


INVERSES = ("unrolled", "lapack")


def small_spd_inverse(a: jax.Array) -> jax.Array:
  """Inverse of small symmetric positive definite matrices by unrolled Gauss-Jordan.

  No pivoting (an SPD matrix's pivots are its Schur complements, all positive). Pure
  elementwise XLA, so on GPU it fuses into the controller's kernels, where ``jnp.linalg.inv``
  is a batched cuSOLVER/cuBLAS LU call per matrix size (see docs/benchmarks.md).
  """
  n = a.shape[-1]
  aug = jnp.concatenate([a, jnp.broadcast_to(jnp.eye(n, dtype=a.dtype), a.shape)], axis=-1)
  for k in range(n):
    row = aug[..., k, :] / aug[..., k, k : k + 1]
    aug = aug - aug[..., :, k : k + 1] * row[..., None, :]
    aug = aug.at[..., k, :].set(row)
  return aug[..., n:]


def _sym_inv(a: jax.Array, eps: float = 1e-6, inverse: str = "unrolled") -> jax.Array:
  """Inverse of a symmetric PSD matrix, regularised near singularities (robosuite uses pinv)."""
  n = a.shape[-1]
  a = a + eps * jnp.eye(n, dtype=a.dtype)
  if inverse == "unrolled":
    return small_spd_inverse(a)
  if inverse == "lapack":
    return jnp.linalg.inv(a)
  raise ValueError(f"unknown inverse {inverse!r}; valid: {INVERSES}")


def operational_space_torque(
  *,
  jacp: jax.Array,
  jacr: jax.Array,
  mass_matrix: jax.Array,
  bias: jax.Array,
  q: jax.Array,
  qvel: jax.Array,
  pos: jax.Array,
  rot: jax.Array,
  target_pos: jax.Array,
  target_rot: jax.Array,
  stiffness_pos: jax.Array,
  stiffness_rot: jax.Array,
  damping_ratio: float,
  posture: jax.Array,
  nullspace_kp: float,
  torque_limit: jax.Array,
  inverse: str = "unrolled",
) -> jax.Array:
  """Joint torques of the impedance law for an n-joint arm.

  Args:
    jacp, jacr: (3, n) translational and rotational Jacobians of the end-effector site.
    mass_matrix: (n, n) joint-space inertia of the arm joints.
    bias: (n,) gravity + Coriolis forces (MuJoCo's ``qfrc_bias``).
    q, qvel: (n,) joint positions and velocities.
    pos, rot: end-effector position (3,) and rotation matrix (3, 3).
    target_pos, target_rot: setpoint.
    stiffness_pos, stiffness_rot: (3,) mass-normalised stiffness per world axis.
    posture: (n,) nullspace posture target.
    torque_limit: (n,) symmetric limits.
    inverse: how the four small SPD inverses are taken, "unrolled" (``small_spd_inverse``)
      or "lapack" (``jnp.linalg.inv``); the same law either way, to float rounding.
  """
  m_inv = _sym_inv(mass_matrix, inverse=inverse)
  vel = jacp @ qvel
  omega = jacr @ qvel
  damping_pos = critical_damping(stiffness_pos, damping_ratio)
  damping_rot = critical_damping(stiffness_rot, damping_ratio)
  force = stiffness_pos * (target_pos - pos) - damping_pos * vel
  torque = stiffness_rot * orientation_error(target_rot, rot) - damping_rot * omega

  jac = jnp.concatenate([jacp, jacr], axis=0)
  lambda_full = _sym_inv(jac @ m_inv @ jac.T, inverse=inverse)
  lambda_pos = _sym_inv(jacp @ m_inv @ jacp.T, inverse=inverse)
  lambda_rot = _sym_inv(jacr @ m_inv @ jacr.T, inverse=inverse)
  wrench = jnp.concatenate([lambda_pos @ force, lambda_rot @ torque])

  # Nullspace posture term, projected so it does not disturb the task space.
  jbar = m_inv @ jac.T @ lambda_full
  nullspace = jnp.eye(q.shape[0], dtype=q.dtype) - jbar @ jac
  kd_n = 2.0 * jnp.sqrt(nullspace_kp)
  posture_torque = mass_matrix @ (nullspace_kp * (posture - q) - kd_n * qvel)

  tau = jac.T @ wrench + bias + nullspace.T @ posture_torque
  return jnp.clip(tau, -torque_limit, torque_limit)

"""Adaptive stiffness law ``K_dot = beta |eps| - gamma E`` and setpoint interpolation."""

from __future__ import annotations

import jax
import jax.numpy as jnp


def adaptive_stiffness_step(
  stiffness: jax.Array,
  error: jax.Array,
  energy: jax.Array,
  *,
  beta: float | jax.Array,
  gamma: float | jax.Array,
  dt: float,
  k_min: float,
  k_max: float,
) -> jax.Array:
  """One explicit-Euler step of the adaptive law, per axis, clipped to ``[k_min, k_max]``.

  Args:
    stiffness: (..., A) current K per axis.
    error: (..., A) feedback error per axis (target minus measured pose).
    energy: (...,) mechanical energy the joints consumed over the last control step (J).
    dt: control period (s).
  """
  k_dot = beta * jnp.abs(error) - gamma * jnp.asarray(energy)[..., None]
  return jnp.clip(stiffness + dt * k_dot, k_min, k_max)


def consumed_energy(torque: jax.Array, qvel: jax.Array, dt: float) -> jax.Array:
  """``sum_j |tau_j qd_j| dt`` for one physics substep (J)."""
  return jnp.sum(jnp.abs(torque * qvel), axis=-1) * dt


def interpolate_setpoint(
  setpoint: jax.Array, waypoint: jax.Array, max_step: float | jax.Array
) -> jax.Array:
  """Moves ``setpoint`` toward ``waypoint`` by at most ``max_step`` (Euclidean)."""
  delta = waypoint - setpoint
  norm = jnp.linalg.norm(delta, axis=-1, keepdims=True)
  scale = jnp.minimum(1.0, max_step / jnp.maximum(norm, 1e-9))
  return setpoint + delta * scale


def wrap_angle(angle: jax.Array) -> jax.Array:
  """Wraps to (-pi, pi]."""
  return jnp.arctan2(jnp.sin(angle), jnp.cos(angle))

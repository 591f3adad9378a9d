"""Position and stiffness affordances and their coupling (SPEC "Affordances").

All functions are pure and act on one primitive call; ``jax.vmap`` them over the batch.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def position_affordance(
  point: jax.Array, keypoints: jax.Array, keypoint_mask: jax.Array, tau: jax.Array, scale: float
) -> jax.Array:
  """MAPLE's dense position affordance.

  ``1`` if ``point`` lies inside the per-axis box ``|c_k - p| <= tau`` of any keypoint, else
  ``1 - tanh(scale * min_k sum_axes max(|c_k - p| - tau, 0))`` (an L1 excess outside the box).

  Args:
    point: (3,) the primitive's reach point (push: its start point).
    keypoints: (N, 3) candidate keypoints; rows with ``keypoint_mask`` False are ignored.
    keypoint_mask: (N,) bool. No valid keypoint gives affordance 0 (MAPLE's empty list).
    tau: scalar or (3,) box half-widths.
    scale: tanh scale (lambda, 10 in the paper).
  """
  excess = jnp.sum(jnp.maximum(jnp.abs(keypoints - point) - tau, 0.0), axis=-1)
  excess = jnp.where(keypoint_mask, excess, jnp.inf)
  return 1.0 - jnp.tanh(scale * jnp.min(excess))


def normalized_stiffness(stiffness: jax.Array, k_min: float, k_max: float) -> jax.Array:
  """Mean over axes of ``(K - K_min) / (K_max - K_min)``, in [0, 1]."""
  return jnp.mean((stiffness - k_min) / (k_max - k_min), axis=-1)


def stiffness_affordance(
  stiffness: jax.Array, k_min: float, k_max: float, scale: float = 1.0
) -> jax.Array:
  """``1 - tanh(lambda_K * k_hat)``: compliance scores high."""
  return 1.0 - jnp.tanh(scale * normalized_stiffness(stiffness, k_min, k_max))


# w = 0.3 (with the unscored term, TaskConfig.couple_unscored), chosen by the CPU suite
# (docs/design.md "Affordance coupling"): at 0.1 the learnt stiffness barely moved.
COUPLING_WEIGHT = 0.3


def coupled_affordance(
  a_pos: jax.Array,
  a_stiff: jax.Array,
  weight: float = COUPLING_WEIGHT,
  a_pos_bonus: jax.Array | None = None,
) -> jax.Array:
  """``a_pos * (1 + w * a_K)``: a compliance bonus on top of MAPLE's position affordance.

  ``a_pos_bonus`` (default ``a_pos``): the position affordance the bonus is scaled by, as
  ``a_pos + w a_K a_pos_bonus``; a smaller keypoint box there (`TaskConfig.coupling_box_scale`)
  pays compliance only where a placement is close, while the position term keeps MAPLE's box.

  SPEC's requirements: far from every keypoint (a_pos -> 0) the position term rules; a
  correctly placed primitive (a_pos = 1) is never worse off than under MAPLE (a >= a_pos at any
  stiffness, so the penalty ``15 (1 - a)`` is at most MAPLE's, and <= 0 inside the box); inside
  the box lower stiffness scores higher (up to ``15 w`` a call, 4.5 at w = 0.3); one default
  for every task. The earlier ``a_pos (1 - w + w a_K)`` taxed perfect placement 3.4-5.7 a call.
  """
  if a_pos_bonus is None:
    return a_pos * (1.0 + weight * a_stiff)
  return a_pos + weight * a_stiff * a_pos_bonus


def unscored_coupled_affordance(a_stiff: jax.Array, weight: float = COUPLING_WEIGHT) -> jax.Array:
  """``1 - w (1 - a_K)``: the stiffness term for a primitive no keypoint scores (atomic, gripper,
  Door's reach), where MAPLE's affordance is 1.

  Never above 1, so repeating such calls earns nothing (a bonus there would pay every one-step
  atomic call); a stiff call costs up to ``15 w tanh(lambda_K)`` (3.4 at w = 0.3), the same
  spread over stiffness as the bonus of a placed primitive.
  """
  return 1.0 - weight * (1.0 - a_stiff)


def taxed_affordance(
  a_pos: jax.Array, a_stiff: jax.Array, weight: float = COUPLING_WEIGHT
) -> jax.Array:
  """``a_pos (1 - w (1 - a_K))``: MAPLE's position affordance times the unscored primitives'
  stiffness term (`TaskConfig.coupling_tax`), so a placed call pays for stiffness as an
  unscored one does and earns no bonus: ``a_pos`` at K_min, ``a_pos (1 - w tanh(lambda_K))``
  at K_max (a penalty of at most ``15 w tanh(lambda_K)`` over MAPLE's, 3.4 at w = 0.3).
  """
  return a_pos * unscored_coupled_affordance(a_stiff, weight)


def affordance_penalty(affordance: jax.Array, factor: float = 15.0) -> jax.Array:
  """The reward term ``-factor * (1 - a)`` (MAPLE's ``aff_penalty_fac``)."""
  return -factor * (1.0 - affordance)

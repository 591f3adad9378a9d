"""One physics substep with a controller evaluated on fresh kinematics, and contact readouts.

``mjx.step`` computes the controls' inputs (Jacobian, mass matrix, bias) for the state before the
step; a controller fed from the previous step's data would lag a substep. This splits the step as
MuJoCo C's ``mj_step1`` / ``mj_step2`` do, so the same controller gives the same trajectory in
MJX and in MuJoCo C.
"""

from __future__ import annotations

from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np
from mujoco import mjx


def step_with_controller(
  m: mjx.Model, d: mjx.Data, controller: Callable[[mjx.Data], jax.Array]
) -> tuple[mjx.Data, jax.Array]:
  """``mj_step1``; ``ctrl = controller(d)``; ``mj_step2``. Returns the new data and the ctrl."""
  d = mjx.fwd_position(m, d)
  d = mjx.fwd_velocity(m, d)
  ctrl = controller(d)
  d = d.replace(ctrl=ctrl)
  d = mjx.fwd_actuation(m, d)
  d = mjx.fwd_acceleration(m, d)
  if d._impl.efc_J.size == 0:
    d = d.replace(qacc=d.qacc_smooth)
  else:
    d = mjx.solve(m, d)
  if m.opt.integrator == mjx.IntegratorType.EULER:
    d = mjx.euler(m, d)
  else:
    d = mjx.implicit(m, d)
  return d, ctrl


def contact_normal_forces(d: mjx.Data) -> jax.Array:
  """Normal force of every contact slot (pyramidal or elliptic cone, condim 1 or 3), in N."""
  c = d._impl.contact
  adr = np.asarray(c.efc_address)
  if adr.size == 0:
    return jnp.zeros((0,))
  dim = np.asarray(c.dim)
  # Pyramidal condim-3 contacts store 4 edge forces whose sum is the normal force; condim 1 one.
  width = np.where(dim == 1, 1, 2 * (dim - 1)).max()
  idx = adr[:, None] + np.arange(width)[None]
  valid = np.arange(width)[None] < np.where(dim == 1, 1, 2 * (dim - 1))[:, None]
  idx = np.where(valid, idx, 0)
  forces = jnp.where(valid, d._impl.efc_force[idx], 0.0)
  return jnp.sum(forces, axis=-1)


def pair_mask(d: mjx.Data, geoms_a: np.ndarray, geoms_b: np.ndarray) -> jax.Array:
  """Per contact slot: does it join a geom of set A with a geom of set B (either order)?"""
  g = d._impl.contact.geom
  if g.shape[0] == 0:
    return jnp.zeros((0,), bool)
  in_a = jnp.isin(g, jnp.asarray(geoms_a))
  in_b = jnp.isin(g, jnp.asarray(geoms_b))
  return (in_a[:, 0] & in_b[:, 1]) | (in_a[:, 1] & in_b[:, 0])


def contact_dist(d: mjx.Data) -> jax.Array:
  return d._impl.contact.dist


def grasped(data: mjx.Data, pads: tuple[int, int], geom: int) -> jax.Array:
  """1.0 where both finger pads touch ``geom`` (contact distance under 2 mm), else 0.0: the grasp
  test of Lift (the cube) and Cleanup (the can)."""
  dist = contact_dist(data)
  touching = []
  for pad in pads:
    mask = pair_mask(data, jnp.array([pad]), jnp.array([geom]))
    touching.append(jnp.any(mask & (dist < 0.002)))
  return (touching[0] & touching[1]).astype(jnp.float32)

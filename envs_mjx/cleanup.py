"""Cleanup: push the jello box to the table-corner target, put the spam can in the wooden box.

Success (the paper's appendix, MAPLE's Cleanup thresholds): the jello box is within 0.10 m (xy)
of the target AND the can is in the box (|dx| < 0.10, |dy| < 0.15 from the box centre and its
centre less than 0.05 m above the table, as MAPLE's ``in_bin``). The "table corner" target is
MAPLE's table centre + (-0.15, 0.15): the real corners of this 0.8 m table are out of reach.

Shaping (MAPLE's Cleanup, not normalised: up to 2, x5 = 10 a step as MAPLE's): ``pnp + push``
with ``pnp = 1`` when the can is in the box, else the best of the staged terms reach
``0.1 (1 - tanh(10 d))``, grasp 0.35, lift ``0.35 + 0.15 (1 - tanh(15 gap to table + 0.15))``
and hover ``0.5 + 0.2 (1 - tanh(10 d_xy to the box))`` (whenever grasped);
``push = 1 - tanh(5 d_xy)`` (``cleanup_reward``).
Objects per reset: xy uniform in front of the robot with at least ``MIN_SEPARATION`` between them
(MAPLE: x in [0, 0.16] relative to the table; shifted to [0, 0.12] here so a push from behind
stays inside the action bounds), yaw uniform.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from mujoco import mjx

from envs_mjx import physics
from envs_mjx.base import PandaPrimitiveEnv, TaskConfig
from impjax.primitives import PrimitiveConfig

BIN_XY = (-0.175, -0.175)
BIN_HALF = (0.10, 0.15)
TARGET_XY = (-0.15, 0.15)
TARGET_RADIUS = 0.10
CAN_HALF = (0.03, 0.0165, 0.025)
JELLO_HALF = (0.042, 0.051, 0.015)
OBJECT_X = (0.0, 0.12)
OBJECT_Y = (-0.14, 0.14)
MIN_SEPARATION = 0.13
BIN_GEOMS = ("bin_floor", "bin_wall_px", "bin_wall_nx", "bin_wall_py", "bin_wall_ny")


def default_config() -> TaskConfig:
  return TaskConfig(
    skills=("atomic", "reach", "grasp", "push", "open"),
    # MAPLE's bounds, with x up to 0.20 so the far objects can be pushed from behind.
    primitives=PrimitiveConfig(
      xyz_bounds=((-0.30, -0.30, 0.80), (0.20, 0.30, 0.95)),
      grasp_push_xyz_bounds=((-0.30, -0.30, 0.80), (0.20, 0.30, 0.85)),
      position_limits=((-0.30, -0.35, 0.75), (0.25, 0.35, 1.15)),
    ),
  )


def _yaw_quat(yaw: jax.Array) -> jax.Array:
  return jnp.array([jnp.cos(yaw / 2), 0.0, 0.0, jnp.sin(yaw / 2)])


def cleanup_reward(
  *,
  ee: jax.Array,
  can: jax.Array,
  table_z: jax.Array,
  grasped: jax.Array,
  in_bin: jax.Array,
  d_bin: jax.Array,
  d_push: jax.Array,
) -> jax.Array:
  """MAPLE's Cleanup reward before the x5 scale: pick-and-place + push, in [0, 2].

  Pick-and-place is 1 in the bin, else the largest staged term: reach 0.1 (1 - tanh(10 d)),
  grasp 0.35, lift 0.35 + 0.15 (1 - tanh(15 z_gap)) and hover 0.5 + 0.2 (1 - tanh(10 d_bin)),
  the last two whenever the can is grasped (robosuite's maple Cleanup: no lift gate on hover).
  Push is 1 - tanh(5 d) of the jello box to its target. Not halved: as MAPLE, up to 10 a step.
  """
  r_reach = 0.1 * (1.0 - jnp.tanh(10.0 * jnp.linalg.norm(ee - can)))
  r_grasp = 0.35 * grasped
  lift_gap = jnp.maximum(table_z + 0.15 - can[2], 0.0)
  r_lift = grasped * (0.35 + 0.15 * (1.0 - jnp.tanh(15.0 * lift_gap)))
  r_hover = grasped * (0.5 + 0.2 * (1.0 - jnp.tanh(10.0 * d_bin)))
  pnp = jnp.where(in_bin > 0, 1.0, jnp.max(jnp.stack([r_reach, r_grasp, r_lift, r_hover])))
  push = 1.0 - jnp.tanh(5.0 * d_push)
  return pnp + push


class CleanupEnv(PandaPrimitiveEnv):
  xml_name = "cleanup.xml"
  force_geom_names = ("table_top", "jello", *BIN_GEOMS[1:])
  randomized_model_fields = (*PandaPrimitiveEnv.randomized_model_fields, "site_pos")

  def _post_init(self) -> None:
    m = self._mj_model
    self._can_body = m.body("can").id
    self._jello_body = m.body("jello").id
    self._can_qpos = m.joint("can_joint").qposadr[0]
    self._jello_qpos = m.joint("jello_joint").qposadr[0]
    self._can_geom = m.geom("can").id
    self._pads = (m.geom("left_pad").id, m.geom("right_pad").id)
    self._bin_geoms = [m.geom(g).id for g in BIN_GEOMS]
    self._target_site = m.site("target").id

  def randomized_model(self, info: dict) -> mjx.Model:
    # The box and the target marker stand on the (randomised) table top.
    m = super().randomized_model(info)
    dz = info["table_dz"]
    return m.replace(
      geom_pos=m.geom_pos.at[jnp.asarray(self._bin_geoms), 2].add(dz),
      site_pos=m.site_pos.at[self._target_site, 2].add(dz),
    )

  def _reset_task(self, rng, qpos, table_z):
    k_xy, k_yaw = jax.random.split(rng)
    # Rejection sampling without a loop: the first of 16 candidate pairs far enough apart.
    low, high = jnp.array([OBJECT_X[0], OBJECT_Y[0]]), jnp.array([OBJECT_X[1], OBJECT_Y[1]])
    cand = jax.random.uniform(k_xy, (16, 2, 2), minval=low, maxval=high)
    ok = jnp.linalg.norm(cand[:, 0] - cand[:, 1], axis=-1) >= MIN_SEPARATION
    fallback = jnp.array([[0.06, -0.09], [0.06, 0.09]])
    xy = jnp.where(jnp.any(ok), cand[jnp.argmax(ok)], fallback)
    yaw = jax.random.uniform(k_yaw, (2,), minval=-jnp.pi, maxval=jnp.pi)
    for i, (adr, half) in enumerate(((self._can_qpos, CAN_HALF), (self._jello_qpos, JELLO_HALF))):
      qpos = qpos.at[adr : adr + 3].set(jnp.array([xy[i, 0], xy[i, 1], table_z + half[2]]))
      qpos = qpos.at[adr + 3 : adr + 7].set(_yaw_quat(yaw[i]))
    return qpos, {}

  # ---- task quantities ------------------------------------------------------------------------
  def can_pos(self, data: mjx.Data) -> jax.Array:
    return data.xpos[self._can_body]

  def jello_pos(self, data: mjx.Data) -> jax.Array:
    return data.xpos[self._jello_body]

  def grasped(self, data: mjx.Data) -> jax.Array:
    """Both finger pads touch the can."""
    return physics.grasped(data, self._pads, self._can_geom)

  def in_bin(self, data: mjx.Data, info: dict) -> jax.Array:
    d = self.can_pos(data)[:2] - jnp.asarray(BIN_XY)
    low = self.can_pos(data)[2] < info["table_z"] + 0.05
    return ((jnp.abs(d[0]) < BIN_HALF[0]) & (jnp.abs(d[1]) < BIN_HALF[1]) & low).astype(jnp.float32)

  def jello_to_target(self, data: mjx.Data) -> jax.Array:
    return jnp.linalg.norm(self.jello_pos(data)[:2] - jnp.asarray(TARGET_XY))

  def _task_obs(self, data, info):
    ee, _ = self.ee_pose(data)
    can, jello = self.can_pos(data), self.jello_pos(data)
    return jnp.concatenate(
      [
        can,
        data.xquat[self._can_body],
        jello,
        data.xquat[self._jello_body],
        can - ee,
        jello - ee,
        jnp.asarray(BIN_XY) - can[:2],
        jnp.asarray(TARGET_XY) - jello[:2],
      ]
    )

  def _task_reward(self, data, info):
    ee, _ = self.ee_pose(data)
    can = self.can_pos(data)
    in_bin, d_push = self.in_bin(data, info), self.jello_to_target(data)
    reward = cleanup_reward(
      ee=ee,
      can=can,
      table_z=info["table_z"],
      grasped=self.grasped(data),
      in_bin=in_bin,
      d_bin=jnp.linalg.norm(can[:2] - jnp.asarray(BIN_XY)),
      d_push=d_push,
    )
    success = ((in_bin > 0) & (d_push <= TARGET_RADIUS)).astype(jnp.float32)
    return reward, success, {}

  def task_stages(self, state):
    data, info = state.data, state.info
    grasped = self.grasped(data) > 0.5  # once: the pad-contact scan serves both stages
    lifted = self.can_pos(data)[2] >= info["table_z"] + CAN_HALF[2] + 0.05
    return {
      "jello_at_target": self.jello_to_target(data) <= TARGET_RADIUS,
      "can_grasped": grasped,
      "can_lifted_5cm": lifted & grasped,
      "can_in_bin": self.in_bin(data, info) > 0.5,
    }

  def keypoints(self, data, info):
    # MAPLE Cleanup: grasp at the can (tau 0.03), push at the jello box (tau [.12, .12, .04]),
    # reach above the box (+0.15 m, tau 0.06).
    reach_kp = jnp.array([BIN_XY[0], BIN_XY[1], info["table_z"] + 0.15])
    points = jnp.zeros((7, 1, 3))
    points = points.at[1, 0].set(reach_kp).at[2, 0].set(reach_kp)
    points = points.at[3, 0].set(self.can_pos(data)).at[4, 0].set(self.jello_pos(data))
    mask = jnp.zeros((7, 1), bool).at[1:5, 0].set(True)
    tau = jnp.full((7, 3), 0.06).at[3].set(0.03).at[4].set(jnp.array([0.12, 0.12, 0.04]))
    return points, mask, tau


def make(config: TaskConfig) -> CleanupEnv:
  return CleanupEnv(config)


__all__ = ["CleanupEnv", "default_config", "make"]

"""Lift: one cube on the table; success when it is lifted 0.20 m (the paper's appendix).

Shaping as MAPLE's Lift (reach + grasp terms) plus a small lift term, because the paper's
success height (0.20 m) is five times MAPLE's (0.04 m): ``(1 - tanh(10 d)) + 0.25 grasped
+ 0.25 grasped * clip(lift / 0.20)`` (at most 1.5), ``SUCCESS_VALUE`` = 2.75 on success,
normalised by it. After the x5 reward scale success pays 5 a call and the best shaped
non-success state 2.73: +2.27 a call, as MAPLE's +2.2 (its 1.25 of 2.25); a lift term as large as
the grasp one (0.75, before) left success only +0.56 above holding the cube just below 0.20 m.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from mujoco import mjx

from envs_mjx import physics
from envs_mjx.base import NOMINAL_TABLE_Z, PandaPrimitiveEnv, TaskConfig
from impjax.primitives import PrimitiveConfig

CUBE_HALF = 0.02
LIFT_SUCCESS = 0.20
MAPLE_LIFT_SUCCESS = 0.04  # robosuite's Lift `_check_success`
LIFT_WEIGHT = 0.25  # shaping for height while grasped, below the success height
REACH_KP_HEIGHT = 0.28  # reach keypoint above the table (m): its box clears the success height
SUCCESS_VALUE = 2.75  # the reward on success before normalisation (shaped terms <= 1.5)
# The grasp's height range (the EE site, at the pads' centre; table frame) for this Panda's
# pads, 2.4 cm tall: from the fingertips 3 mm above the table to the pads overlapping a resting
# cube by half their height. MAPLE's 0.80-0.85 m reaches from the fingertips pressing the table
# (grasps there close late) to pads 2 mm over the cube's top; the learnt IMP-HRL grasps aimed at
# its top (2.1 +- 1.1 cm above the cube's centre) and one reach in five from them dropped the
# cube, while scripted grasps hold anywhere from -1 to +2.5 cm
# (docs/data/cpu-2026-12-18/grasp-drops/). With this range, seed 0 reached 90 % at 75,776 env
# steps with both methods (IMP-HRL 95 %, f_comp 0.98; MAPLE 100 %, 1.00 on 100 episodes),
# where MAPLE's range gave IMP-HRL 96 % at f_comp 0.64 and left MAPLE below 90 % at 246k.
PAD_HALF_HEIGHT = 0.012  # envs_mjx/panda.xml, left_pad/right_pad
GRASP_Z = (
  round(NOMINAL_TABLE_Z + PAD_HALF_HEIGHT + 0.003, 4),
  round(NOMINAL_TABLE_Z + 2 * CUBE_HALF, 4),
)
MAPLE_GRASP_BOUNDS = ((-0.30, -0.30, 0.80), (0.15, 0.30, 0.85))  # before 2026-12-18, session 15


def lift_reward(distance: jax.Array, grasped: jax.Array, lift: jax.Array) -> jax.Array:
  """Lift's reward in [0, 1] from the EE-cube distance, the grasp flag and the lift (m)."""
  success = lift >= LIFT_SUCCESS
  shaped = (
    1.0
    - jnp.tanh(10.0 * distance)
    + 0.25 * grasped
    + LIFT_WEIGHT * grasped * jnp.clip(lift / LIFT_SUCCESS, 0.0, 1.0)
  )
  return jnp.where(success, SUCCESS_VALUE, shaped) / SUCCESS_VALUE


def default_config() -> TaskConfig:
  return TaskConfig(
    skills=("atomic", "reach", "grasp", "push", "open"),
    # Reach must get the cube 0.20 m up, above MAPLE's 0.95 m ceiling.
    primitives=PrimitiveConfig(
      xyz_bounds=((-0.30, -0.30, 0.80), (0.15, 0.30, 1.10)),
      grasp_push_xyz_bounds=((-0.30, -0.30, GRASP_Z[0]), (0.15, 0.30, GRASP_Z[1])),
    ),
  )


class LiftEnv(PandaPrimitiveEnv):
  xml_name = "lift.xml"
  force_geom_names = ("table_top",)

  def _post_init(self) -> None:
    m = self._mj_model
    self._cube_body = m.body("cube").id
    self._cube_qpos = m.joint("cube_joint").qposadr[0]
    self._cube_geom = m.geom("cube").id
    self._pads = (m.geom("left_pad").id, m.geom("right_pad").id)

  def _reset_task(self, rng, qpos, table_z):
    k_xy, k_yaw = jax.random.split(rng)
    xy = jax.random.uniform(k_xy, (2,), minval=-0.03, maxval=0.03)
    yaw = jax.random.uniform(k_yaw, (), minval=-jnp.pi, maxval=jnp.pi)
    quat = jnp.array([jnp.cos(yaw / 2), 0.0, 0.0, jnp.sin(yaw / 2)])
    a = self._cube_qpos
    qpos = qpos.at[a : a + 3].set(jnp.array([xy[0], xy[1], table_z + CUBE_HALF]))
    qpos = qpos.at[a + 3 : a + 7].set(quat)
    return qpos, {}

  def cube_pos(self, data: mjx.Data) -> jax.Array:
    return data.xpos[self._cube_body]

  def grasped(self, data: mjx.Data) -> jax.Array:
    """Both finger pads touch the cube."""
    return physics.grasped(data, self._pads, self._cube_geom)

  def _task_obs(self, data, info):
    cube = self.cube_pos(data)
    ee, _ = self.ee_pose(data)
    quat = data.xquat[self._cube_body]
    return jnp.concatenate([cube, quat, cube - ee, jnp.atleast_1d(cube[2] - info["table_z"])])

  def _task_reward(self, data, info):
    cube = self.cube_pos(data)
    ee, _ = self.ee_pose(data)
    lift = cube[2] - (info["table_z"] + CUBE_HALF)
    success = (lift >= LIFT_SUCCESS).astype(jnp.float32)
    reward = lift_reward(jnp.linalg.norm(ee - cube), self.grasped(data), lift)
    return reward, success, {}

  def task_stages(self, state):
    # MAPLE's own Lift success is a 4 cm lift: reported beside the paper's 0.20 m.
    data, info = state.data, state.info
    lift = self.cube_pos(data)[2] - (info["table_z"] + CUBE_HALF)
    return {"grasped": self.grasped(data) > 0.5, "lifted_4cm": lift >= MAPLE_LIFT_SUCCESS}

  def keypoints(self, data, info):
    cube = self.cube_pos(data)
    # Reach keypoint above the table centre, its whole box above the success height as
    # MAPLE's (+0.10 m, box +-0.06, for its 0.04 m criterion): a grasped cube's centre must
    # reach table + CUBE_HALF + 0.20 and a reach ends up to 2 cm short of its target, so the
    # box is [+0.24, +0.32] (REACH_KP_HEIGHT +- 0.04); grasp at the cube; push has none.
    reach_kp = jnp.array([0.0, 0.0, info["table_z"] + REACH_KP_HEIGHT])
    points = jnp.zeros((7, 1, 3))
    points = points.at[2, 0].set(reach_kp).at[1, 0].set(reach_kp).at[3, 0].set(cube)
    mask = jnp.zeros((7, 1), bool).at[1:4, 0].set(True)
    tau = jnp.full((7, 3), 0.06).at[3].set(0.03).at[2].set(jnp.array([0.08, 0.08, 0.04]))
    return points, mask, tau


def make(config: TaskConfig) -> LiftEnv:
  return LiftEnv(config)


__all__ = ["LiftEnv", "default_config", "lift_reward", "make"]

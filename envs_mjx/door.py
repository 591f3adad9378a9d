"""Door: a hinged door with an L-shaped lever handle and a latch (the paper's appendix).

Success: the door is open 30 deg AND the handle (the grip point on the lever) has moved 0.15 m
from where it was at reset. With the grip point ~0.27 m from the hinge axis, opening 30 deg moves
it ~0.14 m; turning the lever down adds ~0.05 m, so both conditions bind at about 30-32 deg.

Latch: an equality constraint pins the door hinge at 0. The env switches it on at the start of
every control step while the lever is turned less than ``LATCH_RELEASE`` and the door is (nearly)
closed, and off otherwise: MJX has no run-time joint range, but ``eq_active`` is per-env data.
The lever has a return spring, so the robot must hold it down until the door has left the latch.

Shaping (MAPLE's Door, ``reference/maple_robosuite.md`` §1.6): 1 on success, else
``0.25 (1 - tanh(10 d_handle)) + clip(0.25 |q_handle| / (pi/2))``, plus (adapted, because the
paper's 30 deg target is stricter than MAPLE's 0.3 rad) ``0.25 clip(q_door / 30 deg)``.
Door pose per reset (MAPLE's ranges): hinge xy +-0.01 m around its nominal place, yaw offset in
(-0.25, 0) rad; the door stands on the (randomised) table top.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from mujoco import mjx

from envs_mjx.base import PandaPrimitiveEnv, TaskConfig
from impjax.primitives import PrimitiveConfig

DOOR_XY = (0.13, 0.19)  # nominal hinge position (world); the handle is then near (-0.03, -0.03)
DOOR_XY_RANGE = 0.01  # MAPLE: x in [0.07, 0.09], y in [-0.01, 0.01]: +-0.01 m
DOOR_YAW_RANGE = (-0.25, 0.0)  # MAPLE: (-pi/2 - 0.25, -pi/2) about its nominal facing
LATCH_RELEASE = 0.35  # rad of lever turn that frees the door
LATCH_CATCH = 0.05  # rad: the latch only catches a (nearly) closed door
DOOR_SUCCESS = np.deg2rad(30.0)
DOOR_STAGE = np.deg2rad(10.0)  # past the latch's catch: the door is on its way
HANDLE_SUCCESS = 0.15  # m of grip-point displacement


def default_config() -> TaskConfig:
  return TaskConfig(
    skills=("atomic", "reach_osc", "grasp", "push", "open"),
    # MAPLE's Door bounds span 0.30 m per axis around the handle, z in [0.90, 1.20] and lift
    # height 1.15; here they cover the handle (z ~1.0) and its opening arc toward the robot.
    primitives=PrimitiveConfig(
      xyz_bounds=((-0.30, -0.15, 0.85), (0.10, 0.30, 1.20)),
      grasp_push_xyz_bounds=((-0.30, -0.15, 0.85), (0.10, 0.30, 1.20)),
      position_limits=((-0.35, -0.25, 0.75), (0.15, 0.35, 1.25)),
      lift_height=1.10,
    ),
  )


def _rz(yaw: jax.Array) -> jax.Array:
  c, s = jnp.cos(yaw), jnp.sin(yaw)
  return jnp.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


class DoorEnv(PandaPrimitiveEnv):
  xml_name = "door.xml"
  force_geom_names = ("table_top", "handle_bar", "panel")
  _aff_exempt = (0, 1, 5, 6)  # MAPLE Door: reach keypoints None (no penalty)
  randomized_model_fields = (*PandaPrimitiveEnv.randomized_model_fields, "body_pos", "body_quat")

  def _post_init(self) -> None:
    m = self._mj_model
    self._door_body = m.body("door").id
    self._hinge_q = m.joint("door_hinge").qposadr[0]
    self._handle_q = m.joint("handle_hinge").qposadr[0]
    self._grip_site = m.site("handle_grip").id
    self._latch_eq = m.equality("latch").id
    # Lever geometry: pivot in the panel frame, grip in the lever frame (the panel and lever
    # bodies are unrotated in door.xml; tests check grip_point against the simulated site).
    self.pivot_local = np.array(m.body("handle").pos, np.float32)
    self.grip_local = np.array(m.site("handle_grip").pos, np.float32)

  # ---- geometry -------------------------------------------------------------------------------
  def grip_point(
    self, door_pos: jax.Array, door_yaw: jax.Array, hinge: jax.Array, handle: jax.Array
  ) -> jax.Array:
    """World position of the lever's grip point for a door pose, door angle and lever turn."""
    c, s = jnp.cos(handle), jnp.sin(handle)
    g = jnp.asarray(self.grip_local)
    lever = jnp.array([g[0], g[1] * c + g[2] * s, -g[1] * s + g[2] * c])  # about -x
    panel = jnp.asarray(self.pivot_local) + lever
    return door_pos + _rz(door_yaw) @ (_rz(-hinge) @ panel)  # the hinge turns about -z

  def randomized_model(self, info: dict) -> mjx.Model:
    m = super().randomized_model(info)
    yaw = info["door_yaw"]
    quat = jnp.array([jnp.cos(yaw / 2), 0.0, 0.0, jnp.sin(yaw / 2)])
    return m.replace(
      body_pos=m.body_pos.at[self._door_body].set(info["door_pos"]),
      body_quat=m.body_quat.at[self._door_body].set(quat),
    )

  def _reset_task(self, rng, qpos, table_z):
    k_xy, k_yaw = jax.random.split(rng)
    xy = jnp.asarray(DOOR_XY) + jax.random.uniform(
      k_xy, (2,), minval=-DOOR_XY_RANGE, maxval=DOOR_XY_RANGE
    )
    yaw = jax.random.uniform(k_yaw, (), minval=DOOR_YAW_RANGE[0], maxval=DOOR_YAW_RANGE[1])
    door_pos = jnp.array([xy[0], xy[1], table_z])
    handle0 = self.grip_point(door_pos, yaw, jnp.zeros(()), jnp.zeros(()))
    return qpos, {"door_pos": door_pos, "door_yaw": yaw, "handle0": handle0}

  # ---- latch ----------------------------------------------------------------------------------
  def latched(self, data: mjx.Data) -> jax.Array:
    hinge, handle = data.qpos[self._hinge_q], data.qpos[self._handle_q]
    return (handle < LATCH_RELEASE) & (hinge < LATCH_CATCH)

  def control_step(self, state, action, *, record_ctrl: bool = False):
    # Switch the latch from this control step's starting state (see the module docstring).
    data = state.data
    data = data.replace(eq_active=data.eq_active.at[self._latch_eq].set(self.latched(data)))
    return super().control_step(state.replace(data=data), action, record_ctrl=record_ctrl)

  # ---- task -----------------------------------------------------------------------------------
  def handle_pos(self, data: mjx.Data) -> jax.Array:
    return data.site_xpos[self._grip_site]

  def _task_obs(self, data, info):
    handle = self.handle_pos(data)
    ee, _ = self.ee_pose(data)
    yaw = info["door_yaw"]
    return jnp.concatenate(
      [
        handle,
        handle - ee,
        jnp.stack([data.qpos[self._hinge_q], data.qpos[self._handle_q]]),
        info["door_pos"][:2],
        jnp.stack([jnp.cos(yaw), jnp.sin(yaw), self.latched(data).astype(jnp.float32)]),
      ]
    )

  def _task_reward(self, data, info):
    handle = self.handle_pos(data)
    ee, _ = self.ee_pose(data)
    hinge, lever = data.qpos[self._hinge_q], data.qpos[self._handle_q]
    moved = jnp.linalg.norm(handle - info["handle0"])
    success = ((hinge >= DOOR_SUCCESS) & (moved >= HANDLE_SUCCESS)).astype(jnp.float32)
    shaped = (
      0.25 * (1.0 - jnp.tanh(10.0 * jnp.linalg.norm(ee - handle)))
      + jnp.clip(0.25 * jnp.abs(lever) / (0.5 * jnp.pi), -0.25, 0.25)
      + 0.25 * jnp.clip(hinge / DOOR_SUCCESS, 0.0, 1.0)
    )
    return jnp.where(success > 0, 1.0, shaped), success, {}

  def task_stages(self, state):
    data = state.data
    lever, hinge = jnp.abs(data.qpos[self._handle_q]), data.qpos[self._hinge_q]
    return {"latch_released": lever >= LATCH_RELEASE, "door_open_10deg": hinge >= DOOR_STAGE}

  def keypoints(self, data, info):
    # MAPLE Door: grasp at the handle (tau 0.06); reach none (exempt); push [] (always 0).
    points = jnp.zeros((7, 1, 3)).at[3, 0].set(self.handle_pos(data))
    mask = jnp.zeros((7, 1), bool).at[3, 0].set(True)
    tau = jnp.full((7, 3), 0.06)
    return points, mask, tau


def make(config: TaskConfig) -> DoorEnv:
  return DoorEnv(config)


__all__ = ["DoorEnv", "default_config", "make"]

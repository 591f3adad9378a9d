"""Behavior primitives with MAPLE's semantics (reference/maple_robosuite.md §1.4), plus stiffness.

A primitive is a pure function ``(robot, params, phase) -> (waypoint, gripper, phase, done)``
evaluated once per control step. All primitives are evaluated and the active one selected, so a
batch of environments runs different primitives in lock-step (under ``vmap`` a ``switch``
becomes a select anyway, and the primitives are cheap next to physics).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
from flax import struct

from impjax import validation as v
from impjax.control.adaptive import wrap_angle

# Global primitive ids, in MAPLE's SKILL_NAMES order.
ATOMIC, REACH_OSC, REACH, GRASP, PUSH, OPEN, CLOSE = range(7)
PRIMITIVE_NAMES = ("atomic", "reach_osc", "reach", "grasp", "push", "open", "close")
# Position-parameter count of each primitive (SPEC): atomic dxyz, reach xyz, reach_osc xyz,
# grasp xyz+yaw, push xyz+dxyz, gripper none.
POSITION_PARAM_DIM = (3, 3, 3, 4, 6, 0, 0)
MAX_CALLS = (1, 15, 15, 20, 20, 4, 4)
NUM_STIFFNESS = 4  # (Kx, Ky, Kz, Kpsi)


@dataclasses.dataclass(frozen=True)
class PrimitiveConfig:
  """Bounds and thresholds (MAPLE's train.py defaults; tasks override)."""

  xyz_bounds: tuple[tuple[float, ...], tuple[float, ...]] = (
    (-0.30, -0.30, 0.80),
    (0.15, 0.30, 0.95),
  )
  grasp_push_xyz_bounds: tuple[tuple[float, ...], tuple[float, ...]] = (
    (-0.30, -0.30, 0.80),
    (0.15, 0.30, 0.85),
  )
  position_limits: tuple[tuple[float, ...], tuple[float, ...]] = (
    (-0.30, -0.30, 0.75),
    (0.15, 0.30, 1.15),
  )
  push_delta_scale: tuple[float, float, float] = (0.25, 0.25, 0.05)
  atomic_delta_scale: float = 0.05  # m per call
  yaw_range: float = 1.5707963  # yaw param in [-1, 1] -> [-pi/2, pi/2]
  lift_height: float = 0.95
  reach_threshold: float = 0.02
  yaw_threshold: float = 0.20
  num_reach_steps: int = 2
  num_grasp_steps: int = 3
  max_calls: tuple[int, ...] = MAX_CALLS

  def __post_init__(self):
    v.check_fields(self, CHECKS)


# What each field allows (tests assert every field has an entry: add one with a new field).
# Thresholds may be negative: a primitive that never declares itself done (physics tests).
CHECKS: dict[str, v.Kind] = {
  "xyz_bounds": v.box(3),
  "grasp_push_xyz_bounds": v.box(3),
  "position_limits": v.box(3),
  "push_delta_scale": v.sequence_of(v.NON_NEGATIVE, length=3),
  "atomic_delta_scale": v.POSITIVE,
  "yaw_range": v.POSITIVE,
  "lift_height": v.FINITE,
  "reach_threshold": v.FINITE,
  "yaw_threshold": v.FINITE,
  "num_reach_steps": v.NON_NEGATIVE_INT,
  "num_grasp_steps": v.NON_NEGATIVE_INT,
  "max_calls": v.sequence_of(v.POSITIVE_INT, length=len(PRIMITIVE_NAMES)),
}


@struct.dataclass
class PrimitiveState:
  """Per-env state of the running primitive."""

  prim_id: jax.Array  # int32 global id
  params: jax.Array  # (max_param_dim,) normalised parameters in [-1, 1]
  start_pos: jax.Array  # (3,) EE position when the primitive started
  start_yaw: jax.Array
  calls: jax.Array  # int32 control steps executed
  sticky: jax.Array  # int32 steps spent in a sticky phase (grasp: reached/grasped; push: reached)
  phase: jax.Array  # int32, for logging


@struct.dataclass
class PrimitiveCommand:
  waypoint: jax.Array  # (3,)
  yaw: jax.Array  # ()
  gripper: jax.Array  # () -1 open, +1 close, 0 hold
  done: jax.Array  # () bool


def _unnormalize(a: jax.Array, bounds) -> jax.Array:
  low, high = jnp.asarray(bounds[0]), jnp.asarray(bounds[1])
  return low + (high - low) * (jnp.clip(a, -1.0, 1.0) + 1.0) / 2.0


def reach_point(prim_id: jax.Array, params: jax.Array, cfg: PrimitiveConfig) -> jax.Array:
  """The point the affordance is scored at: reach goal, grasp point or push start."""
  free = _unnormalize(params[:3], cfg.xyz_bounds)
  low = _unnormalize(params[:3], cfg.grasp_push_xyz_bounds)
  return jnp.where((prim_id == GRASP) | (prim_id == PUSH), low, free)


def _staged_reach(pos, goal, cfg: PrimitiveConfig):
  """MAPLE's reach state machine, recomputed from the current position every step.

  Returns (waypoint, reached_xyz, phase) with phase 0 init, 1 lifted, 2 hovering, 3 reached.
  """
  th = cfg.reach_threshold
  reached_lift = pos[2] >= cfg.lift_height - th
  reached_xy = jnp.linalg.norm(pos[:2] - goal[:2]) < th
  reached_xyz = jnp.linalg.norm(pos - goal) < th
  lift_wp = jnp.array([pos[0], pos[1], cfg.lift_height])
  over_wp = jnp.array([goal[0], goal[1], cfg.lift_height])
  waypoint = jnp.where(reached_xy | reached_xyz, goal, jnp.where(reached_lift, over_wp, lift_wp))
  phase = jnp.where(reached_xyz, 3, jnp.where(reached_xy, 2, jnp.where(reached_lift, 1, 0)))
  return waypoint, reached_xyz, phase


def primitive_command(
  state: PrimitiveState, pos: jax.Array, yaw: jax.Array, cfg: PrimitiveConfig
) -> tuple[PrimitiveCommand, PrimitiveState]:
  """Waypoint, gripper command and completion of the running primitive at this control step."""
  p = state.params
  pid = state.prim_id
  max_calls = jnp.asarray(cfg.max_calls)[pid]
  last_call = state.calls + 1 >= max_calls

  # Atomic: one delta step from where the primitive started.
  atomic_wp = state.start_pos + jnp.clip(p[:3], -1, 1) * cfg.atomic_delta_scale

  # Reach with lift / hover / descend.
  goal = _unnormalize(p[:3], cfg.xyz_bounds)
  reach_wp, reach_done, reach_phase = _staged_reach(pos, goal, cfg)

  # Reach_osc: straight to the goal.
  osc_done = jnp.linalg.norm(pos - goal) <= cfg.reach_threshold

  # Grasp: staged reach with yaw (held at the start yaw until lifted), then sticky close.
  grasp_goal = _unnormalize(p[:3], cfg.grasp_push_xyz_bounds)
  grasp_yaw = jnp.clip(p[3], -1, 1) * cfg.yaw_range
  g_wp, g_reached, g_phase = _staged_reach(pos, grasp_goal, cfg)
  ori_ok = jnp.abs(wrap_angle(grasp_yaw - yaw)) <= cfg.yaw_threshold
  g_in_sticky = (state.sticky > 0) & (pid == GRASP)
  g_enter = g_reached & ori_ok
  g_wp = jnp.where(g_in_sticky, grasp_goal, g_wp)
  g_yaw = jnp.where((g_phase == 0) & ~g_in_sticky, state.start_yaw, grasp_yaw)
  g_sticky = jnp.where(g_in_sticky | g_enter, state.sticky + 1, 0)
  g_gripper = jnp.where(g_in_sticky | g_enter, 1.0, -1.0)
  g_done = g_sticky >= cfg.num_reach_steps + cfg.num_grasp_steps

  # Push: staged reach to the start point (closed gripper), then sticky push by the delta.
  src = _unnormalize(p[:3], cfg.grasp_push_xyz_bounds)
  dst = src + jnp.clip(p[3:6], -1, 1) * jnp.asarray(cfg.push_delta_scale)
  pu_wp, pu_reached, pu_phase = _staged_reach(pos, src, cfg)
  pu_in_sticky = (state.sticky > 0) & (pid == PUSH)
  pu_sticky = jnp.where(pu_in_sticky | pu_reached, state.sticky + 1, 0)
  pu_wp = jnp.where(pu_in_sticky | pu_reached, dst, pu_wp)
  pu_done = pu_in_sticky & (jnp.linalg.norm(pos - dst) < cfg.reach_threshold)

  hold_wp = state.start_pos

  waypoints = jnp.stack([atomic_wp, goal, reach_wp, g_wp, pu_wp, hold_wp, hold_wp])
  yaws = jnp.stack([state.start_yaw] * 3 + [g_yaw] + [state.start_yaw] * 3)
  grippers = jnp.array([0.0, 0.0, 0.0, 0.0, 1.0, -1.0, 1.0]).at[GRASP].set(g_gripper)
  success = jnp.stack(
    [jnp.array(True), osc_done, reach_done, g_done, pu_done, jnp.array(False), jnp.array(False)]
  )
  stickies = jnp.zeros(7, jnp.int32).at[GRASP].set(g_sticky).at[PUSH].set(pu_sticky)
  phases = jnp.array([0, 0, 0, 0, 0, 0, 0]).at[REACH].set(reach_phase)
  phases = phases.at[GRASP].set(jnp.where(g_sticky > 0, 4, g_phase))
  phases = phases.at[PUSH].set(jnp.where(pu_sticky > 0, 4, pu_phase))

  command = PrimitiveCommand(
    waypoint=waypoints[pid],
    yaw=yaws[pid],
    gripper=grippers[pid],
    done=success[pid] | last_call,
  )
  new_state = state.replace(
    calls=state.calls + 1, sticky=stickies[pid].astype(jnp.int32), phase=phases[pid]
  )
  return command, new_state


def start_primitive(
  prim_id: jax.Array, params: jax.Array, pos: jax.Array, yaw: jax.Array
) -> PrimitiveState:
  return PrimitiveState(
    prim_id=jnp.asarray(prim_id, jnp.int32),
    params=params,
    start_pos=pos,
    start_yaw=yaw,
    calls=jnp.zeros((), jnp.int32),
    sticky=jnp.zeros((), jnp.int32),
    phase=jnp.zeros((), jnp.int32),
  )

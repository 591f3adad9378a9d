"""The primitive state machines of impjax/primitives/library.py in numpy, for one robot.

Same semantics, evaluated for the running primitive only (the JAX version evaluates all seven
and selects, for lock-step batches). ``cfg`` is the exported ``primitives`` dict of meta.json.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from impjax.runtime.control import wrap_angle

ATOMIC, REACH_OSC, REACH, GRASP, PUSH, OPEN, CLOSE = range(7)
PRIMITIVE_NAMES = ("atomic", "reach_osc", "reach", "grasp", "push", "open", "close")


@dataclasses.dataclass
class PrimitiveState:
  prim_id: int  # global id (PRIMITIVE_NAMES)
  params: np.ndarray  # (P,) normalised parameters in [-1, 1]
  start_pos: np.ndarray  # (3,) EE position when the primitive started
  start_yaw: float
  calls: int = 0
  sticky: int = 0
  phase: int = 0


@dataclasses.dataclass
class PrimitiveCommand:
  waypoint: np.ndarray  # (3,)
  yaw: float
  gripper: float  # -1 open, +1 close, 0 hold
  done: bool


def start_primitive(
  prim_id: int, params: np.ndarray, pos: np.ndarray, yaw: float
) -> PrimitiveState:
  return PrimitiveState(
    int(prim_id), np.asarray(params, np.float64), np.array(pos, np.float64), yaw
  )


def _unnormalize(a: np.ndarray, bounds: Any) -> np.ndarray:
  low, high = np.asarray(bounds[0], np.float64), np.asarray(bounds[1], np.float64)
  return low + (high - low) * (np.clip(a, -1.0, 1.0) + 1.0) / 2.0


def _staged_reach(pos: np.ndarray, goal: np.ndarray, cfg: dict) -> tuple[np.ndarray, bool, int]:
  """Lift to ``lift_height``, move over the goal, descend: (waypoint, reached, phase 0-3)."""
  th = cfg["reach_threshold"]
  reached_lift = pos[2] >= cfg["lift_height"] - th
  reached_xy = np.linalg.norm(pos[:2] - goal[:2]) < th
  reached_xyz = np.linalg.norm(pos - goal) < th
  if reached_xy or reached_xyz:
    waypoint = goal
  elif reached_lift:
    waypoint = np.array([goal[0], goal[1], cfg["lift_height"]])
  else:
    waypoint = np.array([pos[0], pos[1], cfg["lift_height"]])
  phase = 3 if reached_xyz else 2 if reached_xy else 1 if reached_lift else 0
  return waypoint, bool(reached_xyz), phase


def _grasp(s: PrimitiveState, pos, yaw, cfg) -> tuple[PrimitiveCommand, int, int]:
  goal = _unnormalize(s.params[:3], cfg["grasp_push_xyz_bounds"])
  grasp_yaw = float(np.clip(s.params[3], -1, 1) * cfg["yaw_range"])
  wp, reached, phase = _staged_reach(pos, goal, cfg)
  in_sticky = s.sticky > 0
  enter = reached and abs(float(wrap_angle(grasp_yaw - yaw))) <= cfg["yaw_threshold"]
  if in_sticky:
    wp = goal
  # The yaw is held at the start yaw until the arm has lifted (phase 0), as in training.
  cmd_yaw = s.start_yaw if (phase == 0 and not in_sticky) else grasp_yaw
  sticky = s.sticky + 1 if (in_sticky or enter) else 0
  gripper = 1.0 if (in_sticky or enter) else -1.0
  done = sticky >= cfg["num_reach_steps"] + cfg["num_grasp_steps"]
  return PrimitiveCommand(wp, cmd_yaw, gripper, done), sticky, 4 if sticky > 0 else phase


def _push(s: PrimitiveState, pos, yaw, cfg) -> tuple[PrimitiveCommand, int, int]:
  src = _unnormalize(s.params[:3], cfg["grasp_push_xyz_bounds"])
  dst = src + np.clip(s.params[3:6], -1, 1) * np.asarray(cfg["push_delta_scale"])
  wp, reached, phase = _staged_reach(pos, src, cfg)
  in_sticky = s.sticky > 0
  sticky = s.sticky + 1 if (in_sticky or reached) else 0
  if in_sticky or reached:
    wp = dst
  done = in_sticky and np.linalg.norm(pos - dst) < cfg["reach_threshold"]
  return PrimitiveCommand(wp, s.start_yaw, 1.0, bool(done)), sticky, 4 if sticky > 0 else phase


def primitive_command(
  s: PrimitiveState, pos: np.ndarray, yaw: float, cfg: dict
) -> tuple[PrimitiveCommand, PrimitiveState]:
  """Waypoint, gripper command and completion of the running primitive at this control step."""
  pos = np.asarray(pos, np.float64)
  pid = s.prim_id
  sticky, phase = 0, 0
  if pid == ATOMIC:
    wp = s.start_pos + np.clip(s.params[:3], -1, 1) * cfg["atomic_delta_scale"]
    cmd = PrimitiveCommand(wp, s.start_yaw, 0.0, True)
  elif pid in (REACH_OSC, REACH):
    goal = _unnormalize(s.params[:3], cfg["xyz_bounds"])
    if pid == REACH_OSC:
      done = bool(np.linalg.norm(pos - goal) <= cfg["reach_threshold"])
      cmd = PrimitiveCommand(goal, s.start_yaw, 0.0, done)
    else:
      wp, done, phase = _staged_reach(pos, goal, cfg)
      cmd = PrimitiveCommand(wp, s.start_yaw, 0.0, done)
  elif pid == GRASP:
    cmd, sticky, phase = _grasp(s, pos, yaw, cfg)
  elif pid == PUSH:
    cmd, sticky, phase = _push(s, pos, yaw, cfg)
  else:  # open / close: hold the start pose, move the gripper, end on the call limit
    cmd = PrimitiveCommand(s.start_pos.copy(), s.start_yaw, -1.0 if pid == OPEN else 1.0, False)
  cmd.done = bool(cmd.done or s.calls + 1 >= cfg["max_calls"][pid])
  new = dataclasses.replace(s, calls=s.calls + 1, sticky=sticky, phase=phase)
  return cmd, new

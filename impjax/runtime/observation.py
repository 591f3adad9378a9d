"""The policy's observation, built as the training env builds it (envs_mjx/base.py ``_obs`` and
the tasks' ``_task_obs``), from the robot and object state the runtime is given.

Each task has a builder ``(robot, objects, meta) -> task part`` and a layout (names and sizes,
written to meta.json). Object state comes from perception on a real robot; the keys below are
what each task needs (see docs/deploy.md).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

ROBOT_LAYOUT = (
  ("ee_pos", 3),
  ("cos_sin_2yaw", 2),  # the gripper is symmetric under pi
  ("gripper_opening", 1),
  ("gripper_closed", 1),
  ("stiffness_normalised", 4),
  ("table_z", 1),
)
TASK_LAYOUTS: dict[str, tuple[tuple[str, int], ...]] = {
  "lift": (("cube_pos", 3), ("cube_quat_wxyz", 4), ("cube_minus_ee", 3), ("cube_height", 1)),
  "door": (
    ("handle_pos", 3),
    ("handle_minus_ee", 3),
    ("hinge_and_lever_angles", 2),
    ("door_xy", 2),
    ("cos_sin_door_yaw_latched", 3),
  ),
}
# The object inputs of each task: name -> shape.
TASK_INPUTS: dict[str, dict[str, tuple[int, ...]]] = {
  "lift": {"cube_pos": (3,), "cube_quat": (4,)},
  "door": {
    "handle_pos": (3,),
    "hinge_angle": (),
    "lever_angle": (),
    "door_pos": (3,),
    "door_yaw": (),
  },
}


def robot_obs(
  ee_pos: np.ndarray,
  yaw: float,
  gripper_width: float,
  gripper_closed: float,
  stiffness: np.ndarray,
  table_z: float,
  meta: Mapping[str, Any],
) -> np.ndarray:
  ctrl = meta["controller"]
  k_hat = (np.asarray(stiffness) - ctrl["k_min"]) / (ctrl["k_max"] - ctrl["k_min"])
  opening = gripper_width / (2 * meta["robot"]["finger_open"])  # sum of both fingers
  return np.concatenate(
    [ee_pos, [np.cos(2 * yaw), np.sin(2 * yaw)], [opening], [gripper_closed], k_hat, [table_z]]
  )


def _lift(ee_pos: np.ndarray, obj: Mapping[str, np.ndarray], table_z: float, meta) -> np.ndarray:
  cube = np.asarray(obj["cube_pos"], np.float64)
  quat = np.asarray(obj["cube_quat"], np.float64)  # (w, x, y, z), as MuJoCo's xquat
  return np.concatenate([cube, quat, cube - ee_pos, [cube[2] - table_z]])


def _door(ee_pos: np.ndarray, obj: Mapping[str, np.ndarray], table_z: float, meta) -> np.ndarray:
  handle = np.asarray(obj["handle_pos"], np.float64)
  hinge, lever = float(obj["hinge_angle"]), float(obj["lever_angle"])
  task = meta["task_constants"]
  # The latch flag the sim computes from the joint angles (envs_mjx/door.py ``latched``).
  latched = float(lever < task["latch_release"] and hinge < task["latch_catch"])
  yaw = float(obj["door_yaw"])
  door_xy = np.asarray(obj["door_pos"], np.float64)[:2]
  return np.concatenate(
    [handle, handle - ee_pos, [hinge, lever], door_xy, [np.cos(yaw), np.sin(yaw), latched]]
  )


TASK_OBS: dict[str, Callable[..., np.ndarray]] = {"lift": _lift, "door": _door}


def check_objects(task: str, objects: Mapping[str, Any]) -> None:
  """One-line ValueError for a missing or misshapen object input."""
  for name, shape in TASK_INPUTS[task].items():
    if name not in objects:
      raise ValueError(f"task {task!r} needs object input {name!r} (has {sorted(objects)})")
    if np.shape(objects[name]) != shape:
      raise ValueError(f"object input {name!r} has shape {np.shape(objects[name])}; want {shape}")


def observation_size(task: str) -> int:
  return sum(n for _, n in ROBOT_LAYOUT) + sum(n for _, n in TASK_LAYOUTS[task])

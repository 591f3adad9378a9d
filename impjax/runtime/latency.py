"""Per-step latency of the runtime: ``python -m impjax.runtime.latency EXPORT_DIR [N]``.

Times ``Runtime.step`` on a fixed plausible state (the robot PC's figure is the one that
counts: run it there), split into steps that run the policy (a primitive is latched) and steps
that only advance the running primitive, and the policy forward pass alone.
"""

from __future__ import annotations

import sys
import time

import numpy as np

from impjax.runtime.control import yaw_rotation
from impjax.runtime.observation import TASK_INPUTS
from impjax.runtime.runtime import RobotState, Runtime


def _state(task: str) -> RobotState:
  objects = {k: np.zeros(s) if s else 0.0 for k, s in TASK_INPUTS[task].items()}
  if task == "lift":
    objects["cube_quat"] = np.array([1.0, 0.0, 0.0, 0.0])
  return RobotState(
    ee_pos=np.array([-0.1, 0.0, 1.0]),
    ee_rot=yaw_rotation(0.0),
    gripper_width=0.08,
    energy=0.5,
    objects=objects,
  )


def measure(folder: str, n: int = 2000) -> dict[str, float]:
  """Median and 99th-percentile microseconds per call."""
  rt = Runtime.load(folder)
  state = _state(rt.task)
  latched, running = [], []
  for _ in range(n):
    t = time.perf_counter()
    cmd = rt.step(state)
    (latched if cmd.new_primitive else running).append(time.perf_counter() - t)
  obs = rt.observation(state)
  fwd = []
  for _ in range(n):
    t = time.perf_counter()
    rt.policy.act(obs)
    fwd.append(time.perf_counter() - t)
  out = {}
  for name, xs in (
    ("step_with_policy", latched),
    ("step_primitive_only", running),
    ("policy", fwd),
  ):
    if xs:
      out[f"{name}_us_median"] = float(np.median(xs) * 1e6)
      out[f"{name}_us_p99"] = float(np.percentile(xs, 99) * 1e6)
      out[f"{name}_count"] = len(xs)
  return out


if __name__ == "__main__":
  res = measure(sys.argv[1], int(sys.argv[2]) if len(sys.argv) > 2 else 2000)
  for k, v in res.items():
    print(f"{k:32s} {v:10.1f}")

"""A numpy-only runtime for an exported IMP-HRL policy (``impjax export``): no JAX, no MuJoCo.

    from impjax.runtime import Runtime, RobotState
    rt = Runtime.load("export/")
    cmd = rt.step(RobotState(ee_pos=..., ee_rot=..., gripper_width=..., energy=..., objects=...))

Every module here imports only numpy and the standard library (tests/test_runtime.py imports
the package with ``jax`` and ``mujoco`` blocked). See docs/deploy.md.
"""

from impjax.runtime.control import EnergyMeter
from impjax.runtime.format import FORMAT_VERSION, ExportFormatError
from impjax.runtime.policy import NumpyPolicy
from impjax.runtime.runtime import Command, RobotState, Runtime

__all__ = [
  "FORMAT_VERSION",
  "Command",
  "EnergyMeter",
  "ExportFormatError",
  "NumpyPolicy",
  "RobotState",
  "Runtime",
]

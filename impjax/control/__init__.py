"""Cartesian impedance control and adaptive stiffness."""

from impjax.control.adaptive import (
  adaptive_stiffness_step,
  consumed_energy,
  interpolate_setpoint,
  wrap_angle,
)
from impjax.control.config import ControllerConfig
from impjax.control.impedance import (
  critical_damping,
  operational_space_torque,
  orientation_error,
  yaw_of,
  yaw_rotation,
)

__all__ = [
  "ControllerConfig",
  "adaptive_stiffness_step",
  "consumed_energy",
  "critical_damping",
  "interpolate_setpoint",
  "operational_space_torque",
  "orientation_error",
  "wrap_angle",
  "yaw_of",
  "yaw_rotation",
]

"""The controller-side laws in numpy (impjax/control/adaptive.py and impedance.py)."""

from __future__ import annotations

import numpy as np


def wrap_angle(angle: np.ndarray | float) -> np.ndarray:
  """Wraps to (-pi, pi]."""
  return np.arctan2(np.sin(angle), np.cos(angle))


def yaw_of(rot: np.ndarray) -> float:
  """Yaw of a gripper-down frame (columns of the grip site's rotation matrix in the world)."""
  rot = np.asarray(rot)
  return float(np.arctan2(rot[1, 0], rot[0, 0]))


def yaw_rotation(yaw: float) -> np.ndarray:
  """Gripper-down orientation rotated by ``yaw`` about world z (the controller's target)."""
  c, s = np.cos(yaw), np.sin(yaw)
  down = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])
  rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
  return rz @ down


def adaptive_stiffness_step(
  stiffness: np.ndarray,
  error: np.ndarray,
  energy: float,
  *,
  beta: float,
  gamma: float,
  dt: float,
  k_min: float,
  k_max: float,
) -> np.ndarray:
  """``K <- clip(K + dt (beta |eps| - gamma E), k_min, k_max)`` per axis (x, y, z, yaw)."""
  k_dot = beta * np.abs(error) - gamma * np.asarray(energy)[..., None]
  return np.clip(stiffness + dt * k_dot, k_min, k_max)


def consumed_energy(torque: np.ndarray, qvel: np.ndarray, dt: float) -> float:
  """``sum_j |tau_j qd_j| dt`` (J) for one sample period."""
  return float(np.sum(np.abs(np.asarray(torque) * np.asarray(qvel)), axis=-1) * dt)


def interpolate_setpoint(setpoint: np.ndarray, waypoint: np.ndarray, max_step: float) -> np.ndarray:
  """Moves ``setpoint`` toward ``waypoint`` by at most ``max_step`` (Euclidean)."""
  delta = waypoint - setpoint
  norm = np.linalg.norm(delta, axis=-1, keepdims=True)
  scale = np.minimum(1.0, max_step / np.maximum(norm, 1e-9))
  return setpoint + delta * scale


def critical_damping(stiffness: np.ndarray, damping_ratio: float = 1.0) -> np.ndarray:
  """``D = 2 zeta sqrt(K)`` (mass-normalised, 1/s)."""
  return 2.0 * damping_ratio * np.sqrt(np.maximum(stiffness, 0.0))


class EnergyMeter:
  """Integrates ``sum_j |tau_j qd_j| dt`` at the robot's own rate (e.g. 1 kHz) between two
  control steps; ``take()`` returns the control step's energy and restarts the count."""

  def __init__(self) -> None:
    self.energy = 0.0

  def add(self, torque: np.ndarray, qvel: np.ndarray, dt: float) -> None:
    self.energy += consumed_energy(torque, qvel, dt)

  def take(self) -> float:
    e, self.energy = self.energy, 0.0
    return e

"""Controller configuration: one typed dataclass, defaults in one place."""

from __future__ import annotations

import dataclasses

from impjax import validation as v
from impjax.control.impedance import INVERSES


@dataclasses.dataclass(frozen=True)
class ControllerConfig:
  """Cartesian impedance controller and adaptive stiffness law.

  Stiffness is mass-normalised (units 1/s^2, robosuite's ``kp``): the physical stiffness is
  ``Lambda @ K``. Axes are (x, y, z, yaw); roll and pitch are held at ``k_roll_pitch``.
  """

  k_min: float = 10.0
  k_max: float = 300.0
  damping_ratio: float = 1.0  # D = 2 * zeta * sqrt(K); zeta = 1 is the paper's D = 2 sqrt(K)
  k_roll_pitch: float = 150.0  # gripper held pointing down
  # Small SPD inverses of the torque law: "unrolled" (fused elementwise code) or "lapack"
  # (jnp.linalg.inv, the batched LU custom call); kept selectable for the GPU before/after.
  inverse: str = "unrolled"
  nullspace_kp: float = 10.0  # robosuite's posture term: M (kp (q0 - q) - 2 sqrt(kp) qd)
  # Adaptive law K <- clip(K + dt (beta |eps| - gamma E)): beta in 1/(s^3 m) (1/(s^3 rad) for
  # yaw), gamma in 1/(s^3 J). beta = gamma = 0 gives a fixed-gain primitive.
  beta: float = 1000.0
  gamma: float = 10.0
  adaptive: bool = True
  # Setpoint interpolation: the setpoint moves toward the primitive's waypoint by at most this
  # much per control step, so stiffness never meets a step in the error. MAPLE sends waypoints
  # directly (interpolate=False).
  interpolate: bool = True
  max_pos_step: float = 0.08  # m per control step
  max_yaw_step: float = 0.3  # rad per control step
  fixed_stiffness: float = 150.0  # MAPLE mode: K fixed here

  def __post_init__(self):
    if self.inverse not in INVERSES:
      raise ValueError(f"controller.inverse must be one of {INVERSES}, got {self.inverse!r}")
    v.check_fields(self, CHECKS)
    if not self.k_min < self.k_max:
      raise ValueError(f"need 0 < k_min < k_max, got [{self.k_min}, {self.k_max}]")


# What each field allows (tests assert every field has an entry: add one with a new field).
CHECKS: dict[str, v.Kind] = {
  "k_min": v.POSITIVE,
  "k_max": v.POSITIVE,
  "damping_ratio": v.POSITIVE,
  "k_roll_pitch": v.POSITIVE,
  "inverse": v.one_of(*INVERSES),
  "nullspace_kp": v.NON_NEGATIVE,
  "beta": v.NON_NEGATIVE,
  "gamma": v.NON_NEGATIVE,
  "adaptive": v.BOOL,
  "interpolate": v.BOOL,
  "max_pos_step": v.POSITIVE,
  "max_yaw_step": v.POSITIVE,
  "fixed_stiffness": v.POSITIVE,
}

"""Methods as configs: IMP-HRL, MAPLE and the paper's ablations (appendix A)."""

from __future__ import annotations

import dataclasses


@dataclasses.dataclass(frozen=True)
class MethodConfig:
  """What distinguishes the methods; everything else is shared code."""

  name: str
  stiffness_action: bool  # parameters carry (Kx, Ky, Kz, Kpsi)
  adaptive: bool  # K_dot = beta |eps| - gamma E inside each primitive
  coupling: bool  # affordance = position x stiffness coupling (else position only)
  interpolate: bool  # setpoint interpolation toward the waypoint (MAPLE: direct waypoints)


METHODS: dict[str, MethodConfig] = {
  "imp-hrl": MethodConfig("imp-hrl", True, True, True, True),
  "maple": MethodConfig("maple", False, False, False, False),
  # case1: stiffness action space + adaptive controller, no coupling.
  "case1": MethodConfig("case1", True, True, False, True),
  # case2: stiffness action space + affordance coupling, no adaptive controller.
  "case2": MethodConfig("case2", True, False, True, True),
  # case3: stiffness action space only.
  "case3": MethodConfig("case3", True, False, False, True),
}


def get_method(name: str) -> MethodConfig:
  try:
    return METHODS[name]
  except KeyError:
    raise ValueError(f"unknown method {name!r}; valid methods: {', '.join(METHODS)}") from None

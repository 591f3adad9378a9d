"""Shared pytest fixtures. MJX compiles slowly on CPU: build envs and jitted functions once.

Keep fixture names specific (owner/purpose in the name) so several test modules can share this
file without clashing.
"""

from __future__ import annotations

import pytest

import impjax  # noqa: F401  (sets the CPU XLA flag before JAX starts)

# Reach (reach_osc: straight to the goal) that never declares itself done within the rollout, so
# one primitive call runs the whole comparison rollout without discrete phase switches.
PHYSICS_REACH_OVERRIDES = dict(
  skills=("reach_osc",),
  reach_threshold=-1.0,
  max_calls=(1, 500, 500, 20, 20, 4, 4),
)


@pytest.fixture(scope="session")
def physics_reach_env():
  """Lift scene with a single never-finishing reach primitive, adaptive stiffness on."""
  import envs_mjx

  return envs_mjx.make("lift", **PHYSICS_REACH_OVERRIDES)

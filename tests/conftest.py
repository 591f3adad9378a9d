"""Shared pytest fixtures. MJX compiles slowly on CPU: build envs and jitted functions once.

Keep fixture names specific (owner/purpose in the name) so several test modules can share this
file without clashing.
"""

from __future__ import annotations

import os

import pytest

# The suite compiles far more than it runs: XLA's backend at optimisation level 0 halves an MJX
# program's compile (Door's vmapped control step: 36 -> 17 s) for a slower run of it (0.19 ->
# 0.29 s a step; docs/benchmarks.md, "Session 35"). Set before JAX starts a backend; inherited by
# the tests' subprocesses. `IMPJAX_TEST_XLA_OPT_LEVEL=default` compiles as users' runs do.
TEST_XLA_OPT_LEVEL = os.environ.get("IMPJAX_TEST_XLA_OPT_LEVEL", "0")
_LEVEL_FLAG = f"--xla_backend_optimization_level={TEST_XLA_OPT_LEVEL}"
if TEST_XLA_OPT_LEVEL != "default" and "xla_backend_optimization_level" not in os.environ.get(
  "XLA_FLAGS", ""
):
  os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + " " + _LEVEL_FLAG).strip()
# XLA's own level, for a program a test runs for hundreds of steps (Door's control step: 0.12 s
# a step at it against 0.29 s at level 0, for 36 s of compile against 17); a program run once
# takes impjax.render.FAST_COMPILE (level 0) whatever the suite's level.
RUN_HEAVY_COMPILE = {"xla_backend_optimization_level": 3}


def default_level_environ() -> dict[str, str]:
  """The environment for a subprocess that runs long: XLA_FLAGS without the level set above."""
  env = dict(os.environ)
  env["XLA_FLAGS"] = " ".join(f for f in env.get("XLA_FLAGS", "").split() if f != _LEVEL_FLAG)
  return env


import impjax  # noqa: E402, F401  (sets the CPU XLA flag before JAX starts)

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

"""MJX Panda tasks: ``envs_mjx.make(name, **overrides)``, ``envs_mjx.names()``."""

from __future__ import annotations

import contextlib
import importlib
import io
from typing import Any

from impjax import _xla_flags  # noqa: F401  (before JAX initialises a backend)

# MJX prints "Failed to import warp" when the optional MJX-Warp backend is absent; we use the
# JAX implementation, so keep that line out of users' logs.
with contextlib.redirect_stdout(io.StringIO()):
  from mujoco import mjx  # noqa: F401

# jaxlib 0.10's batched LAPACK calls can deadlock XLA:CPU (vmapped mjx.step hangs): use plain
# XLA code for small matrices on CPU. See impjax/_cpu_linalg.py.
from impjax import _cpu_linalg

_cpu_linalg.install()

# name -> module; each task module has ``default_config()`` and ``make(config)``.
_TASKS = {
  "lift": "envs_mjx.lift",
  "door": "envs_mjx.door",
  "wipe": "envs_mjx.wipe",
  "cleanup": "envs_mjx.cleanup",
}
# Registered but not a paper task (kept out of `names()`, which callers use as "the tasks"):
# name -> module with ``make(**overrides)``.
_HIDDEN = {"toy": "envs_mjx.toy"}


def _available() -> dict[str, str]:
  out = {}
  for name, module in _TASKS.items():
    if importlib.util.find_spec(module) is not None:
      out[name] = module
  return out


def names() -> list[str]:
  """The registered task names."""
  return sorted(_available())


def default_config(name: str, **overrides: Any):
  """Task ``name``'s TaskConfig, ``overrides`` applied (unknown options raise ValueError)."""
  from envs_mjx.base import apply_overrides

  return apply_overrides(importlib.import_module(_module(name)).default_config(), overrides)


def _module(name: str) -> str:
  tasks = _available()
  if name not in tasks:
    raise ValueError(f"unknown task {name!r}; valid tasks: {', '.join(sorted(tasks))}")
  return tasks[name]


def make(name: str, **overrides: Any):
  """Builds task ``name``; ``overrides`` replace TaskConfig, controller or primitive fields
  (for ``"toy"``: ToyPrimitiveEnv fields)."""
  if name in _HIDDEN:
    return importlib.import_module(_HIDDEN[name]).make(**overrides)
  return importlib.import_module(_module(name)).make(default_config(name, **overrides))

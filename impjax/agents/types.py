"""Shared types of the hybrid SAC agent. The env's `State` and the env protocol live with the
envs (`envs_mjx.types`) and are re-exported here for existing imports."""

from __future__ import annotations

import flax.struct
import jax

from envs_mjx.types import PrimitiveEnv, State

__all__ = ["PrimitiveEnv", "State", "Transition"]


@flax.struct.dataclass
class Transition:
  """One primitive call: decision obs, MAPLE action, primitive reward, obs after it.

  `discount` is the bootstrap mask (1: bootstrap from `next_obs`, 0: true terminal). MAPLE
  sets `terminals_all_false`, so it is 1 everywhere unless the config says otherwise.
  """

  obs: jax.Array
  action: jax.Array
  reward: jax.Array
  next_obs: jax.Array
  discount: jax.Array

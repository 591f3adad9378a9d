"""Shared types of the hybrid SAC agent."""

from __future__ import annotations

from typing import Any, Protocol

import flax.struct
import jax


@flax.struct.dataclass
class State:
  """Brax/Playground-style env state, shared by the MJX tasks and the toy env.

  `data` is the env's physics state (an `mjx.Data` for the MJX tasks).
  """

  data: Any
  obs: jax.Array
  reward: jax.Array
  done: jax.Array
  metrics: dict[str, jax.Array]
  info: dict[str, Any]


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


class PrimitiveEnv(Protocol):
  """The env interface the trainer uses (one env; the trainer vmaps it)."""

  action_size: int
  observation_size: int
  num_primitives: int
  max_param_dim: int

  def reset(self, rng: jax.Array) -> Any: ...

  def step(self, state: Any, action: jax.Array) -> Any: ...

  def control_step(self, state: Any, action: jax.Array) -> Any: ...

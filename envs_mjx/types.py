"""The env layer's types (Brax's `envs/base.py`): the env `State` and the interface a trainer
uses. They live with the envs, so the envs import nothing from the agent package."""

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


class PrimitiveEnv(Protocol):
  """The env interface the trainer uses (one env; the trainer vmaps it)."""

  action_size: int
  observation_size: int
  num_primitives: int
  max_param_dim: int

  @property
  def episode_control_steps(self) -> int:
    """Control steps that cover one whole episode (what an evaluator scans)."""
    ...

  def reset(self, rng: jax.Array) -> Any: ...

  def step(self, state: Any, action: jax.Array) -> Any: ...

  def control_step(self, state: Any, action: jax.Array) -> Any: ...

  def task_stages(self, state: Any) -> dict[str, jax.Array]:
    """The task's intermediate stages at ``state``, each a bool (``{}`` for none): what the
    evaluator reports as the fraction of episodes that reached each (e.g. grasped, lifted)."""
    ...

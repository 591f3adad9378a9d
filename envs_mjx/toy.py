"""A physics-free env with the primitive interface, for tests of the hybrid SAC trainer
(`envs_mjx.make("toy")`; not one of the paper tasks, so not in `envs_mjx.names()`).

`num_primitives` primitives; primitive k takes `durations[k]` control steps. Only primitive
`rewarded_primitive` with its first parameter within `tolerance` of `target_param` earns
reward 1 (when it finishes). The observation is two per-episode random features plus the
episode-time fraction, so the optimum is state independent. Horizon accounting as MAPLE's: a
primitive that ends past `horizon` control steps ends the episode and its transition is
marked invalid (dropped).

`info["beta"]` and `info["gamma"]` are per-env gains, the toy analogue of the adaptive
controller's (reset from the fields; declared persistent, so auto-resets keep values set after
reset): the rewarded band is `tolerance * (1 + beta)` wide and a hit pays
`1 - gamma |theta_0 - target_param|`. The defaults (0, 0) leave the reward as described above.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

from envs_mjx.types import State


@dataclasses.dataclass(frozen=True)
class ToyPrimitiveEnv:
  num_primitives: int = 3
  max_param_dim: int = 2
  durations: tuple[int, ...] = (1, 2, 3)
  rewarded_primitive: int = 2
  target_param: float = 0.5
  tolerance: float = 0.15
  horizon: int = 12
  observation_size: int = 3
  beta: float = 0.0
  gamma: float = 0.0
  # Info keys that describe the env rather than the episode: the rollout's auto-reset keeps them.
  persistent_info_keys = ("beta", "gamma")

  def __post_init__(self):
    if len(self.durations) != self.num_primitives:
      raise ValueError("need one duration per primitive")

  @property
  def action_size(self) -> int:
    return self.num_primitives + self.max_param_dim

  @property
  def episode_control_steps(self) -> int:
    """Control steps that cover one whole episode (the horizon plus the longest primitive)."""
    return self.horizon + max(self.durations)

  def _obs(self, features: jax.Array, t: jax.Array) -> jax.Array:
    return jnp.concatenate([features, (t / self.horizon)[None]]).astype(jnp.float32)

  def reset(self, rng: jax.Array) -> State:
    features = jax.random.uniform(rng, (2,), minval=-1.0, maxval=1.0)
    t = jnp.zeros((), jnp.int32)
    data = {
      "features": features,
      "t": t,
      "primitive": jnp.zeros((), jnp.int32),
      "theta": jnp.zeros((self.max_param_dim,)),
      "remaining": jnp.zeros((), jnp.int32),
    }
    info = {
      "needs_action": jnp.array(True),
      "primitive_done": jnp.array(False),
      "transition_valid": jnp.array(True),
      "beta": jnp.asarray(self.beta, jnp.float32),
      "gamma": jnp.asarray(self.gamma, jnp.float32),
    }
    metrics = {"success": jnp.zeros(()), "max_contact_force": jnp.zeros(())}
    return State(data, self._obs(features, t), jnp.zeros(()), jnp.zeros(()), metrics, info)

  def task_stages(self, state: State) -> dict[str, jax.Array]:
    """``rewarded_called``: the rewarded primitive is running (success needs it, hit or miss)."""
    d = state.data
    return {"rewarded_called": (d["t"] > 0) & (d["primitive"] == self.rewarded_primitive)}

  def control_step(self, state: State, action: jax.Array) -> State:
    d = state.data
    needs = state.info["needs_action"]
    k_new = jnp.argmax(action[: self.num_primitives]).astype(jnp.int32)
    primitive = jnp.where(needs, k_new, d["primitive"])
    theta = jnp.where(needs, action[self.num_primitives :], d["theta"])
    durations = jnp.asarray(self.durations, jnp.int32)
    remaining = jnp.where(needs, durations[primitive], d["remaining"]) - 1
    t = d["t"] + 1
    finished = remaining <= 0
    beta, gamma = state.info["beta"], state.info["gamma"]
    miss = jnp.abs(theta[0] - self.target_param)
    hit = (primitive == self.rewarded_primitive) & (miss < self.tolerance * (1.0 + beta))
    reward = jnp.where(finished & hit, 1.0 - gamma * miss, 0.0)
    done = finished & (t >= self.horizon)
    success = jnp.maximum(state.metrics["success"], jnp.where(finished & hit, 1.0, 0.0))
    data = {**d, "t": t, "primitive": primitive, "theta": theta, "remaining": remaining}
    info = {
      "needs_action": finished,
      "primitive_done": finished,
      "transition_valid": t <= self.horizon,
      "beta": beta,
      "gamma": gamma,
    }
    metrics = {**state.metrics, "success": success}
    return State(
      data,
      self._obs(d["features"], t),
      reward.astype(jnp.float32),
      done.astype(jnp.float32),
      metrics,
      info,
    )

  def step(self, state: State, action: jax.Array) -> State:
    """A whole primitive call: control steps until the primitive finishes."""
    state = self.control_step(state, action)
    return jax.lax.while_loop(
      lambda s: ~s.info["primitive_done"], lambda s: self.control_step(s, action), state
    )


def make(**overrides) -> ToyPrimitiveEnv:
  """`envs_mjx.make("toy", **overrides)`: overrides are ToyPrimitiveEnv fields."""
  return ToyPrimitiveEnv(**overrides)

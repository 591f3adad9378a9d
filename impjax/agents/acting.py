"""Control-step rollouts (training) and first-episode evaluation for primitive envs.

The batch advances one low-level control step at a time, so an env whose primitive finished
takes its next decision at once instead of idling while others finish theirs. A transition
(obs at the decision, action taken, primitive reward, obs after it) is emitted for the envs
whose primitive finished and whose transition is valid; the caller inserts it masked.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import flax.struct
import jax
import jax.numpy as jnp
import numpy as np

from impjax.agents import networks as networks_lib
from impjax.agents.types import PrimitiveEnv, Transition

Params = Any
PolicyFn = Callable[[Params, jax.Array, jax.Array], jax.Array]


@flax.struct.dataclass
class RolloutState:
  """A batch of envs plus what each needs to emit its transition when the primitive ends."""

  env_state: Any
  decision_obs: jax.Array  # [N, obs]
  decision_action: jax.Array  # [N, K + P]
  episode_return: jax.Array  # [N], sum of primitive rewards this episode


def _select(pred: jax.Array, on_true: Any, on_false: Any) -> Any:
  """Per-env `where` over pytrees with a leading batch axis."""

  def sel(a, b):
    p = pred.reshape(pred.shape + (1,) * (b.ndim - 1))
    # Keep `on_false`'s dtype so both `lax.cond` branches agree even if reset and step differ.
    return jnp.where(p, a, b).astype(b.dtype)

  return jax.tree.map(sel, on_true, on_false)


def init_rollout(env: PrimitiveEnv, keys: jax.Array) -> RolloutState:
  """Resets one env per key."""
  env_state = jax.vmap(env.reset)(keys)
  n = keys.shape[0]
  return RolloutState(
    env_state=env_state,
    decision_obs=jnp.zeros((n, env.observation_size), jnp.float32),
    decision_action=jnp.zeros((n, env.action_size), jnp.float32),
    episode_return=jnp.zeros((n,), jnp.float32),
  )


def control_step(
  env: PrimitiveEnv,
  policy: PolicyFn,
  policy_params: Params,
  rollout: RolloutState,
  key: jax.Array,
  *,
  terminals_all_false: bool = True,
) -> tuple[RolloutState, Transition, jax.Array, dict[str, jax.Array]]:
  """One control step for the whole batch; returns (rollout, transitions, mask, stats).

  `mask` marks the rows of `transitions` that may be stored. Envs whose episode ended are
  reset with a fresh `env.reset` (freshly randomised; computed only if any env is done).
  """
  key_policy, key_reset = jax.random.split(key)
  state = rollout.env_state
  n = rollout.decision_obs.shape[0]
  k = env.num_primitives
  # Canonical one-hot so the critics see exactly what the env executed (argmax).
  action = networks_lib.canonical_action(policy(policy_params, state.obs, key_policy), k)
  needs = state.info["needs_action"].astype(bool)
  decision_obs = _select(needs, state.obs, rollout.decision_obs)
  decision_action = _select(needs, action, rollout.decision_action)

  nstate = jax.vmap(env.control_step)(state, action)
  finished = nstate.info["primitive_done"].astype(bool)
  valid = nstate.info["transition_valid"].astype(bool)
  done = finished & (nstate.done > 0.5)
  reward = jnp.where(finished, nstate.reward, 0.0)
  mask = finished & valid
  if terminals_all_false:
    discount = jnp.ones((n,), jnp.float32)
  else:
    discount = 1.0 - done.astype(jnp.float32)
  transitions = Transition(
    obs=decision_obs,
    action=decision_action,
    reward=reward.astype(jnp.float32),
    next_obs=nstate.obs,
    discount=discount,
  )
  episode_return = rollout.episode_return + jnp.where(mask, reward, 0.0)

  def fmean_done(x):
    return jnp.sum(jnp.where(done, x, 0.0))

  stats = {
    "episodes": jnp.sum(done, dtype=jnp.float32),
    "episode_return_sum": fmean_done(episode_return),
    "episode_success_sum": fmean_done(nstate.metrics["success"]),
    "episode_max_contact_force_sum": fmean_done(nstate.metrics["max_contact_force"]),
    "transitions": jnp.sum(mask, dtype=jnp.float32),
    "transition_reward": jnp.sum(jnp.where(mask, reward, 0.0)),
    "dropped_transitions": jnp.sum(finished & ~valid, dtype=jnp.float32),
  }

  def reset_done(s):
    fresh = jax.vmap(env.reset)(jax.random.split(key_reset, n))
    return _select(done, fresh, s)

  next_env_state = jax.lax.cond(jnp.any(done), reset_done, lambda s: s, nstate)
  new_rollout = RolloutState(
    env_state=next_env_state,
    decision_obs=decision_obs,
    decision_action=decision_action,
    episode_return=jnp.where(done, 0.0, episode_return),
  )
  return new_rollout, transitions, mask, stats


@flax.struct.dataclass
class _EvalCarry:
  env_state: Any
  active: jax.Array  # [N] bool: first episode still running
  episode_return: jax.Array
  length: jax.Array  # control steps
  calls: jax.Array  # primitive calls
  success: jax.Array
  max_contact_force: jax.Array
  sequence: jax.Array  # [N, T] primitive ids, -1 padded
  stiffness_sum: jax.Array  # [N, A] summed over the episode's control steps (zeros if none)


def make_evaluator(
  env: PrimitiveEnv,
  networks: networks_lib.HybridSACNetworks,
  *,
  num_envs: int,
  num_control_steps: int,
  deterministic: bool = True,
) -> Callable[[Params, jax.Array], dict[str, jax.Array]]:
  """Jitted `evaluate(policy_params, key) -> per-env arrays` of each env's first episode.

  Runs `num_control_steps` control steps from fresh resets (choose the horizon plus the
  longest primitive). Returns `success`, `episode_return`, `episode_length`,
  `primitive_calls`, `max_contact_force`, `finished` (episode ended in the window),
  `primitive_sequence` `[N, num_control_steps]` (-1 padded) and `mean_stiffness` `[N, A]`
  (the env's `info["stiffness"]` averaged over the episode; zeros if it has none), all for the
  first episode.
  """
  policy = networks_lib.make_inference_fn(networks)
  k = env.num_primitives

  def evaluate(policy_params: Params, key: jax.Array) -> dict[str, jax.Array]:
    key_reset, key_roll = jax.random.split(key)
    state = jax.vmap(env.reset)(jax.random.split(key_reset, num_envs))
    carry = _EvalCarry(
      env_state=state,
      active=jnp.ones((num_envs,), bool),
      episode_return=jnp.zeros((num_envs,)),
      length=jnp.zeros((num_envs,), jnp.int32),
      calls=jnp.zeros((num_envs,), jnp.int32),
      success=jnp.zeros((num_envs,)),
      max_contact_force=jnp.zeros((num_envs,)),
      sequence=jnp.full((num_envs, num_control_steps), -1, jnp.int32),
      stiffness_sum=jnp.zeros(
        (num_envs,) + state.info.get("stiffness", jnp.zeros((num_envs, 1))).shape[1:]
      ),
    )

    def body(c: _EvalCarry, step_key):
      s = c.env_state
      action = policy(policy_params, s.obs, step_key, deterministic)
      needs = s.info["needs_action"].astype(bool) & c.active
      primitive = jnp.argmax(action[:, :k], axis=-1).astype(jnp.int32)
      rows = jnp.arange(num_envs)
      sequence = c.sequence.at[rows, jnp.where(needs, c.calls, num_control_steps)].set(
        primitive, mode="drop"
      )
      ns = jax.vmap(env.control_step)(s, action)
      finished = ns.info["primitive_done"].astype(bool) & c.active
      done = finished & (ns.done > 0.5)
      c = _EvalCarry(
        env_state=ns,
        active=c.active & ~done,
        episode_return=c.episode_return + jnp.where(finished, ns.reward, 0.0),
        length=c.length + c.active.astype(jnp.int32),
        calls=c.calls + needs.astype(jnp.int32),
        success=jnp.where(c.active, ns.metrics["success"], c.success),
        max_contact_force=jnp.where(c.active, ns.metrics["max_contact_force"], c.max_contact_force),
        sequence=sequence,
        stiffness_sum=c.stiffness_sum
        + jnp.where(c.active[:, None], ns.info.get("stiffness", c.stiffness_sum), 0.0),
      )
      return c, None

    carry, _ = jax.lax.scan(body, carry, jax.random.split(key_roll, num_control_steps))
    return {
      "success": carry.success,
      "episode_return": carry.episode_return,
      "episode_length": carry.length,
      "primitive_calls": carry.calls,
      "max_contact_force": carry.max_contact_force,
      "finished": ~carry.active,
      "primitive_sequence": carry.sequence,
      "mean_stiffness": carry.stiffness_sum / jnp.maximum(carry.length, 1)[:, None],
    }

  return jax.jit(evaluate)


def summarize_eval(result: dict[str, Any], prefix: str = "eval/") -> dict[str, float]:
  """Scalar summary of `make_evaluator`'s output (host side)."""
  r = jax.device_get(result)
  success = np.asarray(r["success"]) > 0.5
  force = np.asarray(r["max_contact_force"])
  return {
    f"{prefix}episode_success": float(success.mean()),
    f"{prefix}episode_return": float(np.mean(r["episode_return"])),
    f"{prefix}episode_length": float(np.mean(r["episode_length"])),
    f"{prefix}primitive_calls": float(np.mean(r["primitive_calls"])),
    f"{prefix}max_contact_force_success_mean": float(force[success].mean())
    if success.any()
    else float("nan"),
    f"{prefix}max_contact_force_success_std": float(force[success].std())
    if success.any()
    else float("nan"),
    f"{prefix}finished_fraction": float(np.mean(r["finished"])),
  }

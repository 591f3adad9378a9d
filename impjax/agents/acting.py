"""Control-step rollouts (training) and first-episode evaluation for primitive envs.

The batch advances one low-level control step at a time, so an env whose primitive finished
takes its next decision at once instead of idling while others finish theirs. A transition
(obs at the decision, action taken, primitive reward, obs after it) is emitted for the envs
whose primitive finished and whose transition is valid; the caller inserts it masked.

The batch itself (vmapped, auto-reset, persistent info such as the adaptive gains) is the env
layer's `envs_mjx.wrappers.AutoReset` (with its helpers `batched`, `set_info`,
`persistent_keys`).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import flax.struct
import jax
import jax.numpy as jnp
import numpy as np

from envs_mjx import wrappers
from envs_mjx.wrappers import batched, set_info
from impjax.agents import networks as networks_lib
from impjax.agents.types import PrimitiveEnv, Transition

_select = wrappers.select

Params = Any
PolicyFn = Callable[[Params, jax.Array, jax.Array], jax.Array]


@flax.struct.dataclass
class RolloutState:
  """A batch of envs plus what each needs to emit its transition when the primitive ends."""

  env_state: Any
  decision_obs: jax.Array  # [N, obs]
  decision_action: jax.Array  # [N, K + P]
  episode_return: jax.Array  # [N], sum of primitive rewards this episode


def init_rollout(env: PrimitiveEnv, keys: jax.Array) -> RolloutState:
  """Resets one env per key."""
  env_state = batched(env, "reset")(keys)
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
  keep_info: Sequence[str] = (),
) -> tuple[RolloutState, Transition, jax.Array, dict[str, jax.Array]]:
  """One control step for the whole batch; returns (rollout, transitions, mask, stats).

  `mask` marks the rows of `transitions` that may be stored. Envs whose episode ended are
  reset by `wrappers.AutoReset(env, keep_info)` (fresh, freshly randomised resets that keep
  their `persistent_keys(env, keep_info)` info entries).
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

  nstate, next_env_state, done = wrappers.AutoReset(env, keep_info).step(state, action, key_reset)
  finished = nstate.info["primitive_done"].astype(bool)
  valid = nstate.info["transition_valid"].astype(bool)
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
  calls_to_success: jax.Array  # [N] primitive calls up to the first success (0: none yet)
  max_contact_force: jax.Array
  sequence: jax.Array  # [N, T] primitive ids, -1 padded
  stiffness_sum: jax.Array  # [N, A] summed over the episode's control steps (zeros if none)
  running: jax.Array  # [N] index of the primitive running (latched at its decision)
  stages: dict[str, jax.Array]  # name -> [N] bool: the task stage was reached in the episode
  final: Any = None  # `final_fn`'s pytree (leading axis N) at the step the first episode ended


def _eval_carry0(
  state: Any, num_envs: int, num_control_steps: int, stages: tuple[str, ...] = ()
) -> _EvalCarry:
  """The evaluator's scan carry at the first control step (fresh resets ``state``; ``stages``:
  the names of the env's `task_stages`)."""
  return _EvalCarry(
    env_state=state,
    active=jnp.ones((num_envs,), bool),
    episode_return=jnp.zeros((num_envs,)),
    length=jnp.zeros((num_envs,), jnp.int32),
    calls=jnp.zeros((num_envs,), jnp.int32),
    success=jnp.zeros((num_envs,)),
    calls_to_success=jnp.zeros((num_envs,), jnp.int32),
    max_contact_force=jnp.zeros((num_envs,)),
    sequence=jnp.full((num_envs, num_control_steps), -1, jnp.int32),
    stiffness_sum=jnp.zeros(
      (num_envs,) + state.info.get("stiffness", jnp.zeros((num_envs, 1))).shape[1:]
    ),
    running=jnp.zeros((num_envs,), jnp.int32),
    stages={k: jnp.zeros((num_envs,), bool) for k in stages},
  )


def _eval_outputs(carry: _EvalCarry, trace: dict[str, Any]) -> dict[str, jax.Array]:
  """The evaluator's per-env results from its final carry and per-step ``trace`` (time-major
  from the scan; returned env-major)."""
  extra = jax.tree.map(lambda x: jnp.swapaxes(x, 0, 1), trace)
  return {
    **extra,
    "success": carry.success,
    "episode_return": carry.episode_return,
    "episode_length": carry.length,
    "primitive_calls": carry.calls,
    "max_contact_force": carry.max_contact_force,
    "finished": ~carry.active,
    "primitive_sequence": carry.sequence,
    "calls_to_success": carry.calls_to_success,
    "mean_stiffness": carry.stiffness_sum / jnp.maximum(carry.length, 1)[:, None],
    "stages": carry.stages,
    **({} if carry.final is None else {"final": carry.final}),
  }


def make_evaluator(
  env: PrimitiveEnv,
  networks: networks_lib.HybridSACNetworks,
  *,
  num_envs: int,
  num_control_steps: int,
  deterministic: bool = True,
  record_trace: bool = False,
  final_fn: Callable[[Any], Any] | None = None,
  trace_fn: Callable[[Any, jax.Array, Any], Any] | None = None,
) -> Callable[..., dict[str, jax.Array]]:
  """Jitted `evaluate(policy_params, key, info=None) -> per-env arrays` of each first episode.

  Runs `num_control_steps` control steps from fresh resets (choose the horizon plus the
  longest primitive); `info` (optional `{key: value}`) is written into every env's info after
  reset (`set_info`, e.g. the adaptive gains). Returns `success`, `episode_return`,
  `episode_length`, `primitive_calls`, `max_contact_force`, `finished` (episode ended in the
  window), `primitive_sequence` `[N, num_control_steps]` (-1 padded), `calls_to_success` (the
  calls made up to and including the one during which success was first reached; 0 if never:
  MAPLE truncates sketches there, `metrics.success_sketches`) and `mean_stiffness`
  `[N, A]` (the env's `info["stiffness"]` averaged over the episode; zeros if it has none), all
  for the first episode. With `record_trace`, also per control step `stiffness_trace`
  `[N, T, A]` (after the step) and `primitive_trace` `[N, T]` (the running primitive's index
  into the policy's primitives; -1 once the first episode is over). With `final_fn` (batched
  env state -> pytree with leading axis N), also `final`: its value at the control step that
  ended each env's first episode (e.g. the stains left on Wipe when the episode ran out).
  With `trace_fn` (batched state, action, next state -> pytree with leading axis N), also
  `trace`: its value at every control step, `[N, T, ...]`; the first episode is its first
  `episode_length` steps.
  """
  policy = networks_lib.make_inference_fn(networks)
  k = env.num_primitives

  def evaluate(
    policy_params: Params, key: jax.Array, info: Mapping[str, Any] | None = None
  ) -> dict[str, jax.Array]:
    key_reset, key_roll = jax.random.split(key)
    state = batched(env, "reset")(jax.random.split(key_reset, num_envs))
    state = set_info(state, info or {})
    stage_fn = batched(env, "task_stages")
    # The stages reached start False; only their names are read here.
    stage_names = tuple(jax.eval_shape(stage_fn, state))
    carry = _eval_carry0(state, num_envs, num_control_steps, stage_names)
    if final_fn is not None:
      carry = carry.replace(final=final_fn(state))

    def body(c: _EvalCarry, step_key):
      s = c.env_state
      action = policy(policy_params, s.obs, step_key, deterministic)
      needs = s.info["needs_action"].astype(bool) & c.active
      primitive = jnp.argmax(action[:, :k], axis=-1).astype(jnp.int32)
      running = jnp.where(needs, primitive, c.running)
      rows = jnp.arange(num_envs)
      sequence = c.sequence.at[rows, jnp.where(needs, c.calls, num_control_steps)].set(
        primitive, mode="drop"
      )
      ns = batched(env, "control_step")(s, action)
      finished = ns.info["primitive_done"].astype(bool) & c.active
      done = finished & (ns.done > 0.5)
      calls = c.calls + needs.astype(jnp.int32)
      first_success = c.active & (ns.metrics["success"] > 0.5) & (c.success < 0.5)
      new = _EvalCarry(
        env_state=ns,
        active=c.active & ~done,
        episode_return=c.episode_return + jnp.where(finished, ns.reward, 0.0),
        length=c.length + c.active.astype(jnp.int32),
        calls=calls,
        success=jnp.where(c.active, ns.metrics["success"], c.success),
        calls_to_success=jnp.where(first_success, calls, c.calls_to_success),
        max_contact_force=jnp.where(c.active, ns.metrics["max_contact_force"], c.max_contact_force),
        sequence=sequence,
        stiffness_sum=c.stiffness_sum
        + jnp.where(c.active[:, None], ns.info.get("stiffness", c.stiffness_sum), 0.0),
        running=running,
        stages={
          k: c.stages[k] | (c.active & v) for k, v in stage_fn(ns).items()
        },  # the step that ends an episode counts, as for success
        final=None if final_fn is None else _select(c.active, final_fn(ns), c.final),
      )
      trace = {}
      if record_trace:
        k_now = ns.info["stiffness"] if "stiffness" in ns.info else jnp.zeros_like(c.stiffness_sum)
        trace["stiffness_trace"] = jnp.where(c.active[:, None], k_now, 0.0)
        trace["primitive_trace"] = jnp.where(c.active, running, -1)
      if trace_fn is not None:
        trace["trace"] = trace_fn(s, action, ns)
      return new, trace

    carry, trace = jax.lax.scan(body, carry, jax.random.split(key_roll, num_control_steps))
    return _eval_outputs(carry, trace)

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
    f"{prefix}max_contact_force_mean": float(force.mean()),
    f"{prefix}finished_fraction": float(np.mean(r["finished"])),
    **{f"{prefix}stage/{k}": float(np.mean(v)) for k, v in r.get("stages", {}).items()},
  }


def make_eval_fn(
  env: PrimitiveEnv,
  networks: networks_lib.HybridSACNetworks,
  *,
  num_envs: int,
  num_control_steps: int,
  seed: int = 0,
  deterministic: bool = True,
  replica_info: Mapping[str, Any] | None = None,
  num_replicas: int | None = None,
) -> Callable[[Any, int], dict[str, Any]]:
  """An `eval_fn` for `train`: deterministic first-episode rollouts, `eval/*` summaries.

  For replicated training give the same `replica_info` as `train` (or just `num_replicas`,
  e.g. for seeds only): params then carry a leading G axis, replica g is evaluated with its
  envs' `info` set to `replica_info[k][g]` (on the same episodes as every other replica), and
  every summary is a float64 array `[G]`.
  """
  evaluator = make_evaluator(
    env,
    networks,
    num_envs=num_envs,
    num_control_steps=num_control_steps,
    deterministic=deterministic,
  )
  if replica_info is None and num_replicas is None:

    def eval_fn(params: Any, epoch: int) -> dict[str, float]:
      t0 = time.time()
      key = jax.random.fold_in(jax.random.PRNGKey(seed), epoch)
      out = summarize_eval(evaluator(params.policy, key))
      out["eval/epoch_eval_time"] = time.time() - t0
      return out

    return eval_fn

  info = {k: jnp.asarray(v) for k, v in (replica_info or {}).items()}
  batched_eval = jax.jit(jax.vmap(evaluator, in_axes=(0, None, 0)))

  def replica_eval_fn(params: Any, epoch: int) -> dict[str, Any]:
    t0 = time.time()
    key = jax.random.fold_in(jax.random.PRNGKey(seed), epoch)
    results = jax.device_get(batched_eval(params.policy, key, info))
    count = jax.tree.leaves(params.policy)[0].shape[0]
    rows = [summarize_eval(_replica(results, g)) for g in range(count)]
    return _stack_replica_rows(rows, time.time() - t0)

  return replica_eval_fn


def _replica(tree: Any, g: int) -> Any:
  """Replica g of a pytree with a leading replica axis."""
  return jax.tree.map(lambda x: x[g], tree)


def _stack_replica_rows(rows: list[dict[str, float]], seconds: float) -> dict[str, Any]:
  """Per-replica `summarize_eval` rows -> one float64 array `[G]` per summary, plus the time."""
  out = {k: np.array([r[k] for r in rows]) for k in rows[0]}
  out["eval/epoch_eval_time"] = seconds
  return out


def make_replica_eval_fn(
  evaluator: Callable, *, num_replicas: int, seed: int = 0
) -> Callable[[Any, int], dict[str, Any]]:
  """An `eval_fn` for replicated `train` that runs an existing `make_evaluator` program once per
  replica (no new program to compile, unlike `make_eval_fn`'s vmap over replicas): every
  replica on the same episodes, each `eval/*` summary a float64 array `[G]`."""

  def eval_fn(params: Any, epoch: int) -> dict[str, Any]:
    t0 = time.time()
    key = jax.random.fold_in(jax.random.PRNGKey(seed), epoch)
    rows = [summarize_eval(evaluator(_replica(params.policy, g), key)) for g in range(num_replicas)]
    return _stack_replica_rows(rows, time.time() - t0)

  return eval_fn

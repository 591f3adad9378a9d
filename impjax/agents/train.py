"""Hybrid SAC training (MAPLE's algorithm), Brax `training/` style.

One epoch is one XLA call: `pmap` over the local devices of a `lax.scan` over `num_chunks`
chunks, each a scan of control steps for the whole env batch (masked replay insertion) then a
scan of SGD steps. The `TrainingState` is donated. The prefill is the same program with its
SGD steps off (a `cond`), run for whole epochs' rollouts, so a cold start compiles the MJX
rollout once, not twice (a prefill of another length gets a program of its own). Envs and
replay are sharded over devices; learner state is replicated and kept in sync by `pmean`ing
gradients over axis `'i'`.

Multi-host: call `jax.distributed.initialize()` first. `num_envs`, `batch_size` and
`replay_capacity` are global and split evenly over all devices of all processes; each process
drives its local devices and `pmean` runs across processes. Every process must call `train`
with the same arguments and seed (the learner is initialised identically everywhere; env
randomness is folded with the global device index).

Replicas: `train(..., replica_info={"beta": [G], ...}, replica_seeds=[G])` trains G independent
agents at once on the same devices (a `vmap` over a leading replica axis inside the `pmap`):
each replica has its own learner, optimisers, replay, envs and rng, and its envs' `info[k]`
set to `replica_info[k][g]` (kept through auto-resets). Used for beta/gamma sweeps and for
several seeds at once; without these arguments nothing changes.

train's options (beyond the budget, callbacks and checkpoints of its own docstring):
- A non-finite loss sets `training/nonfinite` and, with `stop_on_nonfinite`, raises
  `NonFiniteLossError` carrying the last good params (saving them is the caller's job).
- `state_checkpoint_fn(epoch, env_steps, state)` receives the whole per-device training state
  (learner, optimisers, replay, envs, rng; host arrays) alongside `checkpoint_fn`; give
  `restore_state_fn(like) -> (state, env_steps)` to continue such a run exactly where it
  stopped (no prefill; the epoch counter, replay and entropy schedule carry on).
- Replicas: `replica_info={key: [G, ...]}` sets `info[key]` of replica g's envs to
  `replica_info[key][g]` after every reset (the key must exist in the env's reset info, with
  that per-env shape); `replica_seeds` (G ints) gives replica g the run of
  `train(seed=replica_seeds[g])` (default: every replica uses `seed`). Replica g then matches a
  single run with those seed and info values, to float tolerance. With replicas, the returned
  params and the params given to `eval_fn`/`checkpoint_fn` have a leading G axis, and every
  per-run metric is a float64 array `[G]` (`training/epoch`, `env_steps` (per replica),
  `epoch_time`, `walltime` stay floats; `training/sps` counts all replicas' env steps).
  `eval_fn` must accept and return such values (see `make_eval_fn`'s `replica_info`);
  `restore_params` warm-starts every replica from the same params. `stop_on_nonfinite` stops
  when any replica's loss is non-finite.
- Early stops (the last epoch run is then treated as the final one: eval, checkpoints):
  `time_limit_s` ends training after the first epoch that finishes past that many seconds of
  wall-clock (prefill and compilation included); `stop_fn(metrics)` is asked after every eval
  and ends training when it returns True (e.g. once eval success reaches a target).
- `status_fn(phase)` is told when each start-up phase begins ("init", "prefill", "epoch 1",
  "eval", "training"), so a caller can say what the first, compiling minutes are spent on.
- `profile_dir`: write a `jax.profiler` trace of `profile_trace_epochs` epochs after the first
  to `profile_dir/trace` and a per-epoch breakdown (device, host, eval, checkpoint seconds,
  recompiles, and the rollout and update chunks timed alone) to `profile_dir/profile.json`
  (`impjax.agents.profile`). It blocks on every epoch, so the loop runs without overlap.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import flax.struct
import jax
import jax.numpy as jnp
import numpy as np
import optax

from envs_mjx import wrappers
from impjax.agents import acting, replay
from impjax.agents import losses as losses_lib
from impjax.agents import networks as networks_lib
from impjax.agents import profile as profile_lib
from impjax.agents.config import SACConfig, get_config
from impjax.agents.types import PrimitiveEnv, Transition

Params = Any
Metrics = dict[str, Any]
AXIS = "i"


class NonFiniteLossError(FloatingPointError):
  """A loss became NaN/inf in epoch `epoch` (1-based); `params` are the last good ones."""

  def __init__(self, message: str, *, epoch: int, env_steps: int, params: Any, metrics: Metrics):
    super().__init__(message)
    self.epoch = epoch
    self.env_steps = env_steps
    self.params = params
    self.metrics = metrics


@flax.struct.dataclass
class AgentParams:
  """Everything needed to act or to warm-start learning (no optimiser state)."""

  policy: Params
  q: Params
  target_q: Params
  log_alpha: dict[str, jax.Array]


@flax.struct.dataclass
class LearnerState:
  policy_params: Params
  q_params: Params
  target_q_params: Params
  log_alpha: dict[str, jax.Array]
  policy_optimizer_state: optax.OptState
  q_optimizer_state: optax.OptState
  alpha_optimizer_state: optax.OptState
  gradient_steps: jax.Array

  def agent_params(self) -> AgentParams:
    return AgentParams(self.policy_params, self.q_params, self.target_q_params, self.log_alpha)


@flax.struct.dataclass
class TrainingState:
  """Per-device state; `learner`, `key`, `epoch` are replicated, the rest sharded."""

  learner: LearnerState
  replay: replay.ReplayState
  rollout: acting.RolloutState
  key: jax.Array
  epoch: jax.Array


@flax.struct.dataclass
class Optimizers:
  policy: optax.GradientTransformation = flax.struct.field(pytree_node=False)
  q: optax.GradientTransformation = flax.struct.field(pytree_node=False)
  alpha: optax.GradientTransformation = flax.struct.field(pytree_node=False)


def make_networks(env: PrimitiveEnv, config: SACConfig) -> networks_lib.HybridSACNetworks:
  """MAPLE's networks sized for `env`."""
  return networks_lib.make_hybrid_sac_networks(
    observation_size=env.observation_size,
    num_primitives=env.num_primitives,
    param_size=env.max_param_dim,
    policy_hidden_layer_sizes=config.policy_hidden_layer_sizes,
    q_hidden_layer_sizes=config.q_hidden_layer_sizes,
    q_layer_norm=config.q_layer_norm,
  )


def make_optimizers(config: SACConfig) -> Optimizers:
  def adam(lr: float) -> optax.GradientTransformation:
    if config.max_grad_norm is None:
      return optax.adam(lr)
    return optax.chain(optax.clip_by_global_norm(config.max_grad_norm), optax.adam(lr))

  return Optimizers(
    policy=adam(config.policy_learning_rate),
    q=adam(config.q_learning_rate),
    alpha=adam(config.alpha_learning_rate),
  )


def init_learner(
  networks: networks_lib.HybridSACNetworks,
  config: SACConfig,
  key: jax.Array,
  params: AgentParams | None = None,
) -> LearnerState:
  """Fresh learner (or one warm-started from `params`, with fresh optimiser states)."""
  optimizers = make_optimizers(config)
  if params is None:
    key_policy, key_q = jax.random.split(key)
    q_params = networks.q_network.init(key_q)
    init_la = jnp.asarray(config.init_log_alpha, jnp.float32)
    params = AgentParams(
      policy=networks.policy_network.init(key_policy),
      q=q_params,
      target_q=q_params,
      log_alpha={"s": init_la, "p": init_la},
    )
  return LearnerState(
    policy_params=params.policy,
    q_params=params.q,
    target_q_params=params.target_q,
    log_alpha=params.log_alpha,
    policy_optimizer_state=optimizers.policy.init(params.policy),
    q_optimizer_state=optimizers.q.init(params.q),
    alpha_optimizer_state=optimizers.alpha.init(params.log_alpha),
    gradient_steps=jnp.zeros((), jnp.int32),
  )


def _apply_gradients(
  optimizers: Optimizers,
  config: SACConfig,
  learner: LearnerState,
  grads: tuple[Params, Params, dict[str, jax.Array]],
  pmean: Callable[[Any], Any],
) -> LearnerState:
  """The gradient update (Brax's `gradient_update_fn`): Adam steps on the `pmean`ed policy, Q
  and temperature gradients, the alpha cap, then the Polyak target update."""
  policy_grads, q_grads, alpha_grads = grads

  def apply(optimizer, grads, opt_state, params):
    updates, opt_state = optimizer.update(pmean(grads), opt_state, params)
    return optax.apply_updates(params, updates), opt_state

  policy_params, policy_opt = apply(
    optimizers.policy, policy_grads, learner.policy_optimizer_state, learner.policy_params
  )
  q_params, q_opt = apply(optimizers.q, q_grads, learner.q_optimizer_state, learner.q_params)
  log_alpha, alpha_opt = apply(
    optimizers.alpha, alpha_grads, learner.alpha_optimizer_state, learner.log_alpha
  )
  if config.max_alpha is not None:
    log_alpha = jax.tree.map(lambda la: jnp.minimum(la, math.log(config.max_alpha)), log_alpha)
  tau = config.tau
  target_q_params = jax.tree.map(
    lambda t, q: (1.0 - tau) * t + tau * q, learner.target_q_params, q_params
  )
  return LearnerState(
    policy_params=policy_params,
    q_params=q_params,
    target_q_params=target_q_params,
    log_alpha=log_alpha,
    policy_optimizer_state=policy_opt,
    q_optimizer_state=q_opt,
    alpha_optimizer_state=alpha_opt,
    gradient_steps=learner.gradient_steps + 1,
  )


def _hold_policy(new: LearnerState, old: LearnerState, hold: jax.Array) -> LearnerState:
  """`new` with the policy, temperatures and their optimiser states of `old` where `hold`
  (`policy_delay_env_steps`: the critics learn alone)."""

  def keep(a: Any, b: Any) -> Any:
    return jax.tree.map(lambda x, y: jnp.where(hold, y, x), a, b)

  return new.replace(
    policy_params=keep(new.policy_params, old.policy_params),
    policy_optimizer_state=keep(new.policy_optimizer_state, old.policy_optimizer_state),
    log_alpha=keep(new.log_alpha, old.log_alpha),
    alpha_optimizer_state=keep(new.alpha_optimizer_state, old.alpha_optimizer_state),
  )


def make_sgd_step(
  networks: networks_lib.HybridSACNetworks,
  config: SACConfig,
  axis_name: str | None = AXIS,
) -> Callable[[LearnerState, Transition, jax.Array, jax.Array], tuple[LearnerState, Metrics]]:
  """`sgd_step(learner, transitions, key, env_steps) -> (learner, metrics)`.

  `env_steps` (env steps since the start of training, prefill included) drives the entropy
  target schedule and `policy_delay_env_steps`.

  `transitions` is this device's share of the global batch and `key` is the same on every
  device: row i of device d uses `fold_in(key, d * local_batch + i)`, so a split batch sees
  the noise of the whole batch. Gradients and metrics are `pmean`ed over `axis_name`.
  """
  optimizers = make_optimizers(config)
  actor_loss, critic_loss, alpha_loss = losses_lib.make_losses(
    networks, discount=config.discount, reward_scale=config.reward_scale
  )

  def pmean(x):
    return x if axis_name is None else jax.lax.pmean(x, axis_name)

  def sgd_step(
    learner: LearnerState, transitions: Transition, key: jax.Array, env_steps: jax.Array
  ) -> tuple[LearnerState, Metrics]:
    batch = transitions.reward.shape[0]
    offset = 0 if axis_name is None else jax.lax.axis_index(axis_name) * batch
    row_keys = jax.vmap(functools.partial(jax.random.fold_in, key))(offset + jnp.arange(batch))
    actor_keys = jax.vmap(lambda k: jax.random.fold_in(k, 0))(row_keys)
    critic_keys = jax.vmap(lambda k: jax.random.fold_in(k, 1))(row_keys)

    # Every loss sees the pre-step parameters, as MAPLE computes all losses before stepping.
    (a_loss, a_aux), policy_grads = jax.value_and_grad(actor_loss, has_aux=True)(
      learner.policy_params,
      learner.q_params,
      learner.log_alpha,
      transitions.obs,
      actor_keys,
    )
    (c_loss, c_aux), q_grads = jax.value_and_grad(critic_loss, has_aux=True)(
      learner.q_params,
      learner.policy_params,
      learner.target_q_params,
      learner.log_alpha,
      transitions,
      critic_keys,
    )
    target_s, target_p = losses_lib.entropy_targets(
      env_steps,
      num_primitives=networks.num_primitives,
      param_size=networks.param_size,
      schedule_env_steps=config.entropy_schedule_env_steps,
      factor_s=config.target_entropy_factor_s,
      init_factor_s=config.init_target_entropy_factor_s,
      target_p=config.target_entropy_p,
      init_target_p=config.init_target_entropy_p,
    )
    al_loss, alpha_grads = jax.value_and_grad(alpha_loss)(
      learner.log_alpha,
      a_aux["expected_log_pi_s"],
      a_aux["expected_log_pi_p"],
      target_s,
      target_p,
    )

    new_learner = _apply_gradients(
      optimizers, config, learner, (policy_grads, q_grads, alpha_grads), pmean
    )
    if config.policy_delay_env_steps > 0:
      new_learner = _hold_policy(new_learner, learner, env_steps < config.policy_delay_env_steps)
    metrics = {
      "actor_loss": a_loss,
      "critic_loss": c_loss,
      "alpha_loss": al_loss,
      "entropy_s": -a_aux["expected_log_pi_s"],
      "log_pi_p": a_aux["expected_log_pi_p"],
      "expected_q": a_aux["expected_q"],
      "q_mean": c_aux["q_mean"],
      "q_target_mean": c_aux["q_target_mean"],
      "alpha_s": jnp.exp(learner.log_alpha["s"]),
      "alpha_p": jnp.exp(learner.log_alpha["p"]),
      "target_entropy_s": target_s,
      "target_entropy_p": target_p,
    }
    metrics = pmean(metrics)
    finite = jnp.isfinite(a_loss) & jnp.isfinite(c_loss) & jnp.isfinite(al_loss)
    metrics["nonfinite"] = 1.0 - pmean(finite.astype(jnp.float32))
    return new_learner, metrics

  return sgd_step


def _unreplicate(tree: Any) -> Any:
  return jax.tree.map(lambda x: x[0], tree)


def _replica_setup(
  env: PrimitiveEnv,
  seed: int,
  replica_info: Mapping[str, Any] | None,
  replica_seeds: Sequence[int] | None,
) -> tuple[int | None, list[int], dict[str, np.ndarray]]:
  """(G or None, one seed per replica, info values with a leading G axis), validated."""
  if replica_info is None and replica_seeds is None:
    return None, [seed], {}
  info = {k: np.asarray(v) for k, v in (replica_info or {}).items()}
  sizes = {len(replica_seeds)} if replica_seeds is not None else set()
  for k, v in info.items():
    if v.ndim == 0:
      raise ValueError(f"replica_info[{k!r}] needs a leading replica axis, got a scalar")
    sizes.add(v.shape[0])
  if not sizes:
    raise ValueError("replica_info is empty: give it keys, or give replica_seeds")
  if len(sizes) != 1:
    raise ValueError(f"replica_info and replica_seeds disagree on the replica count: {sizes}")
  (count,) = sizes
  if count < 1:
    raise ValueError("need at least one replica")
  if info:
    like = jax.eval_shape(env.reset, jax.random.PRNGKey(0)).info
    for k, v in info.items():
      if k not in like:
        raise ValueError(f"replica_info key {k!r} is not in the env's info; it has {sorted(like)}")
      if v.shape[1:] != tuple(like[k].shape):
        raise ValueError(
          f"replica_info[{k!r}] has shape {v.shape}; expected ({count},) + {like[k].shape}"
        )
      info[k] = v.astype(like[k].dtype)
  seeds = list(replica_seeds) if replica_seeds is not None else [seed] * count
  return count, [int(s) for s in seeds], info


def _host_metrics(m: Metrics, replicated: bool) -> dict[str, Any]:
  """Device metrics -> host floats (single run) or float64 arrays over replicas."""
  if replicated:
    return {k: np.asarray(v, np.float64) for k, v in m.items()}
  return {k: float(v) for k, v in m.items()}


def _prefill_host_metrics(stats: Metrics, replicated: bool) -> dict[str, Any]:
  """The prefill's device stats -> `prefill/transitions` on the host (blocks on the prefill)."""
  host = _host_metrics(_unreplicate(jax.device_get(stats)), replicated)
  return {"prefill/transitions": host["transitions"]}


def _local_sizes(
  config: SACConfig, num_envs: int, max_devices_per_host: int | None
) -> tuple[list, int, int, int, int]:
  """(local devices, their count, envs, batch and replay capacity per device); the global
  sizes must split evenly over all devices of all processes."""
  local_devices = jax.local_devices()[:max_devices_per_host]
  local_count = len(local_devices)
  device_count = local_count * jax.process_count()
  for name, value in (
    ("num_envs", num_envs),
    ("batch_size", config.batch_size),
    ("replay_capacity", config.replay_capacity),
  ):
    if value % device_count:
      raise ValueError(f"{name}={value} is not divisible by the device count {device_count}")
  local_envs = num_envs // device_count
  local_batch = config.batch_size // device_count
  local_capacity = config.replay_capacity // device_count
  if local_capacity < local_envs:
    raise ValueError(
      f"replay capacity per device ({local_capacity}) is below the envs per device ({local_envs})"
    )
  return local_devices, local_count, local_envs, local_batch, local_capacity


def _epoch_metrics(m: Metrics, prefill_metrics: Metrics, replicated: bool) -> Metrics:
  """One epoch's host metrics as `training/*` (plus the prefill's): the mean primitive reward
  per transition and the episode sums as per-episode means (NaN without episodes)."""
  episodes = m.pop("episodes")
  transitions = m.get("transitions", 0.0)
  # Mean primitive reward of this epoch's transitions: a learning signal every epoch, where
  # episode returns only arrive when an episode ends.
  m["primitive_reward"] = m.pop("transition_reward") / np.maximum(transitions, 1.0)
  sums = {k: m.pop(k) for k in list(m) if k.endswith("_sum")}
  metrics = {**prefill_metrics, **{f"training/{k}": v for k, v in m.items()}}
  metrics["training/episodes"] = episodes
  for k, v in sums.items():
    if replicated:
      with np.errstate(invalid="ignore", divide="ignore"):
        per_episode = np.where(episodes > 0, v / episodes, np.nan)
    else:
      per_episode = v / episodes if episodes else float("nan")
    metrics[f"training/{k[: -len('_sum')]}"] = per_episode
  if not replicated:
    metrics["training/primitive_reward"] = float(metrics["training/primitive_reward"])
  return metrics


@dataclasses.dataclass(frozen=True)
class _Plan:
  """A run's sizes, per device and per epoch."""

  local_devices: list
  local_count: int
  local_envs: int
  local_batch: int
  local_capacity: int
  steps_per_chunk: int
  updates_per_chunk: int
  rollout_steps: int  # control steps per env per epoch
  prefill_steps: int
  env_steps_per_epoch: int
  prefill_env_steps: int
  num_epochs: int
  eval_every: int
  checkpoint_every: int


def _plan(
  env: PrimitiveEnv,
  config: SACConfig,
  num_envs: int,
  num_epochs: int | None,
  num_env_steps: int | None,
  eval_every: int | None,
  checkpoint_every: int | None,
  max_devices_per_host: int | None,
) -> _Plan:
  """`train`'s sizes from its arguments (checked)."""
  if (num_epochs is None) == (num_env_steps is None):
    raise ValueError("give exactly one of num_epochs and num_env_steps")
  if env.action_size != env.num_primitives + env.max_param_dim:
    raise ValueError(
      f"env.action_size {env.action_size} != num_primitives {env.num_primitives} + "
      f"max_param_dim {env.max_param_dim}"
    )
  local_devices, local_count, local_envs, local_batch, local_capacity = _local_sizes(
    config, num_envs, max_devices_per_host
  )
  rollout_steps = config.rollout_steps(num_envs)
  prefill_steps = config.prefill_steps(num_envs)
  env_steps_per_epoch = rollout_steps * num_envs
  prefill_env_steps = prefill_steps * num_envs
  if num_epochs is None:
    num_epochs = max(0, math.ceil((num_env_steps - prefill_env_steps) / env_steps_per_epoch))
  if eval_every is None:
    eval_every = config.epochs_for(config.eval_every_env_steps, num_envs)
  return _Plan(
    local_devices=local_devices,
    local_count=local_count,
    local_envs=local_envs,
    local_batch=local_batch,
    local_capacity=local_capacity,
    steps_per_chunk=rollout_steps // config.num_chunks,
    updates_per_chunk=config.updates_per_chunk(),
    rollout_steps=rollout_steps,
    prefill_steps=prefill_steps,
    env_steps_per_epoch=env_steps_per_epoch,
    prefill_env_steps=prefill_env_steps,
    num_epochs=num_epochs,
    eval_every=eval_every,
    checkpoint_every=eval_every if checkpoint_every is None else checkpoint_every,
  )


@dataclasses.dataclass(frozen=True)
class _Programs:
  """A run's per-device programs: pure functions of a `TrainingState` (before pmap)."""

  init_local: Callable[[jax.Array, dict[str, jax.Array]], TrainingState]
  prefill: Callable[[TrainingState], tuple[TrainingState, Metrics]]
  rollout_chunk: Callable[[TrainingState], tuple[TrainingState, Metrics]]
  update_chunk: Callable[[TrainingState], tuple[TrainingState, Metrics]]
  sample_chunk: Callable[[TrainingState], jax.Array]
  training_epoch: Callable[[TrainingState, jax.Array], tuple[TrainingState, Metrics]]
  row_size: int


def _make_programs(
  env: PrimitiveEnv,
  config: SACConfig,
  plan: _Plan,
  networks: networks_lib.HybridSACNetworks,
  keep_info: tuple[str, ...],
  restore_params: AgentParams | None,
) -> _Programs:
  """The init, prefill and epoch programs (and the epoch's chunks, for the profiler)."""
  policy = networks_lib.make_inference_fn(networks)
  sgd_step = make_sgd_step(networks, config, AXIS)
  example = Transition(
    obs=jnp.zeros((env.observation_size,)),
    action=jnp.zeros((env.action_size,)),
    reward=jnp.zeros(()),
    next_obs=jnp.zeros((env.observation_size,)),
    discount=jnp.zeros(()),
  )
  flatten, unflatten, row_size = replay.make_flattener(example)

  def device_key(key: jax.Array) -> jax.Array:
    # Replicated key -> a key unique to this device (of all processes).
    return jax.random.fold_in(key, jax.lax.axis_index(AXIS))

  def init_local(key: jax.Array, info: dict[str, jax.Array]) -> TrainingState:
    key_learner, key_env, key_next = jax.random.split(key, 3)
    env_keys = jax.random.split(device_key(key_env), plan.local_envs)
    rollout = acting.init_rollout(env, env_keys)
    rollout = rollout.replace(env_state=wrappers.set_info(rollout.env_state, info))
    return TrainingState(
      learner=init_learner(networks, config, key_learner, restore_params),
      replay=replay.init(plan.local_capacity, row_size),
      rollout=rollout,
      key=key_next,
      epoch=jnp.zeros((), jnp.int32),
    )

  def rollout_body(ts: TrainingState, _) -> tuple[TrainingState, Metrics]:
    key, key_step = jax.random.split(ts.key)
    rollout, transitions, mask, stats = acting.control_step(
      env,
      policy,
      ts.learner.policy_params,
      ts.rollout,
      device_key(key_step),
      terminals_all_false=config.terminals_all_false,
      keep_info=keep_info,
    )
    buffer = replay.insert(ts.replay, flatten(transitions), mask)
    return ts.replace(rollout=rollout, replay=buffer, key=key), stats

  def update_body(ts: TrainingState, _) -> tuple[TrainingState, Metrics]:
    key, key_sample, key_sgd = jax.random.split(ts.key, 3)
    rows = replay.sample(ts.replay, device_key(key_sample), plan.local_batch)
    # Env steps at the start of this epoch: the entropy schedule is defined in env steps.
    env_steps_now = plan.prefill_env_steps + ts.epoch * plan.env_steps_per_epoch
    learner, metrics = sgd_step(ts.learner, unflatten(rows), key_sgd, env_steps_now)
    return ts.replace(learner=learner, key=key), metrics

  def sum_stats(stats: Metrics) -> Metrics:
    return jax.lax.psum(jax.tree.map(jnp.sum, stats), AXIS)

  def prefill(ts: TrainingState) -> tuple[TrainingState, Metrics]:
    ts, stats = jax.lax.scan(rollout_body, ts, None, length=plan.prefill_steps)
    return ts, sum_stats(stats)

  def rollout_chunk(ts: TrainingState) -> tuple[TrainingState, Metrics]:
    return jax.lax.scan(rollout_body, ts, None, length=plan.steps_per_chunk)

  def update_chunk(ts: TrainingState) -> tuple[TrainingState, Metrics]:
    return jax.lax.scan(update_body, ts, None, length=plan.updates_per_chunk)

  def sample_chunk(ts: TrainingState) -> jax.Array:
    # The update chunk's replay sampling alone (the sum keeps the gathers alive).
    def body(key, _):
      key, key_sample, _ = jax.random.split(key, 3)
      rows = unflatten(replay.sample(ts.replay, device_key(key_sample), plan.local_batch))
      return key, sum(jnp.sum(x) for x in jax.tree.leaves(rows))

    return jax.lax.scan(body, ts.key, None, length=plan.updates_per_chunk)[1]

  def training_epoch(ts: TrainingState, learn: jax.Array) -> tuple[TrainingState, Metrics]:
    def chunk(ts, _):
      ts, stats = rollout_chunk(ts)
      ts, metrics = _update_if(learn, update_chunk, ts)
      return ts, (stats, metrics)

    ts, (stats, metrics) = jax.lax.scan(chunk, ts, None, length=config.num_chunks)
    nonfinite = jnp.max(metrics.pop("nonfinite"))
    metrics = jax.tree.map(jnp.mean, metrics)
    metrics["nonfinite"] = nonfinite
    metrics["replay_size"] = jax.lax.psum(ts.replay.size, AXIS).astype(jnp.float32)
    epoch = ts.epoch + jnp.asarray(learn, jnp.int32)
    return ts.replace(epoch=epoch), {**sum_stats(stats), **metrics}

  return _Programs(
    init_local, prefill, rollout_chunk, update_chunk, sample_chunk, training_epoch, row_size
  )


@dataclasses.dataclass(frozen=True)
class _Hooks:
  """`train`'s callbacks and stop rules (see `train`)."""

  progress_fn: Callable[[int, Metrics], None] | None
  eval_fn: Callable[[AgentParams, int], Mapping[str, float]] | None
  checkpoint_fn: Callable[[int, int, AgentParams], None] | None
  state_checkpoint_fn: Callable[[int, int, Any], None] | None
  stop_fn: Callable[[Metrics], bool] | None
  status: Callable[[str], None]
  time_limit_s: float | None
  stop_on_nonfinite: bool


def _epoch_loop(
  epoch_fn: Callable,
  ts: TrainingState,
  plan: _Plan,
  hooks: _Hooks,
  prof: Any,
  *,
  start_epoch: int,
  env_steps: int,
  prefill_stats: Metrics | None,
  replicas: int | None,
  start: float,
) -> tuple[TrainingState, AgentParams, Metrics]:
  """Runs the epochs; returns the last state, the last good params and the last metrics."""
  replicated = replicas is not None
  prefill_metrics: Metrics = {}
  metrics: Metrics = {}
  # Only the params are copied out (not the optimiser states): fewer device ops per epoch.
  last_good = _unreplicate(ts.learner.agent_params())
  for epoch in range(start_epoch, plan.num_epochs):
    if epoch == start_epoch:
      hooks.status(f"epoch {epoch + 1}")
    t0 = time.time()
    prof.epoch_start(epoch - start_epoch)
    ts, m = epoch_fn(ts)
    if prefill_stats is not None:
      prefill_metrics, prefill_stats = _prefill_host_metrics(prefill_stats, replicated), None
    prof.device_done((ts, m))
    # One transfer of the replicated metrics, then the first device's row on the host (slicing
    # on the device first would dispatch one op per metric).
    m = _host_metrics(_unreplicate(jax.device_get(m)), replicated)
    epoch_time = time.time() - t0
    env_steps += plan.env_steps_per_epoch
    metrics = _epoch_metrics(m, prefill_metrics, replicated)
    metrics.update(
      {
        "training/epoch": epoch + 1,
        "training/env_steps": env_steps,
        "training/sps": (replicas or 1) * plan.env_steps_per_epoch / epoch_time,
        "training/epoch_time": epoch_time,
        "training/walltime": time.time() - start,
      }
    )
    if np.any(metrics["training/nonfinite"] > 0) and hooks.stop_on_nonfinite:
      if hooks.progress_fn is not None:
        hooks.progress_fn(env_steps, metrics)
      raise NonFiniteLossError(
        f"non-finite loss in epoch {epoch + 1} (env step {env_steps}); "
        "`params` holds the last good parameters",
        epoch=epoch + 1,
        env_steps=env_steps,
        params=last_good,
        metrics=metrics,
      )
    last_good = _unreplicate(ts.learner.agent_params())
    timed_out = hooks.time_limit_s is not None and time.time() - start >= hooks.time_limit_s
    last = epoch == plan.num_epochs - 1 or timed_out
    if hooks.eval_fn is not None and ((epoch + 1) % plan.eval_every == 0 or last):
      hooks.status("eval")
      with prof.span("eval"):
        metrics.update(hooks.eval_fn(last_good, epoch + 1))
      if hooks.stop_fn is not None and hooks.stop_fn(metrics):
        last = True
    metrics["training/stopped_early"] = float(last and epoch != plan.num_epochs - 1)
    if hooks.progress_fn is not None:
      hooks.progress_fn(env_steps, metrics)
    hooks.status("training")
    _checkpoint(hooks, prof, epoch + 1, env_steps, last_good, ts, last, plan)
    prof.epoch_end()
    if last:
      break
  if prefill_stats is not None:  # no epochs: the prefill's figures are the metrics
    metrics = _prefill_host_metrics(prefill_stats, replicated)
  return ts, last_good, metrics


def _checkpoint(
  hooks: _Hooks,
  prof: Any,
  epoch: int,
  env_steps: int,
  params: AgentParams,
  ts: TrainingState,
  last: bool,
  plan: _Plan,
) -> None:
  """Checkpoints every `checkpoint_every` epochs and after the last one (the profiler's
  checkpoint span covers every epoch, saving or not)."""
  due = epoch % plan.checkpoint_every == 0 or last
  with prof.span("checkpoint"):
    if due and hooks.checkpoint_fn is not None:
      hooks.checkpoint_fn(epoch, env_steps, params)
    if due and hooks.state_checkpoint_fn is not None:
      hooks.state_checkpoint_fn(epoch, env_steps, jax.device_get(ts))


def train(
  env: PrimitiveEnv,
  config: SACConfig | None = None,
  *,
  num_envs: int,
  seed: int = 0,
  num_epochs: int | None = None,
  num_env_steps: int | None = None,
  progress_fn: Callable[[int, Metrics], None] | None = None,
  eval_fn: Callable[[AgentParams, int], Mapping[str, float]] | None = None,
  eval_every: int | None = None,
  checkpoint_fn: Callable[[int, int, AgentParams], None] | None = None,
  checkpoint_every: int | None = None,
  restore_params: AgentParams | None = None,
  state_checkpoint_fn: Callable[[int, int, Any], None] | None = None,
  restore_state_fn: Callable[[Any], tuple[Any, int]] | None = None,
  max_devices_per_host: int | None = None,
  stop_on_nonfinite: bool = True,
  replica_info: Mapping[str, Any] | None = None,
  replica_seeds: Sequence[int] | None = None,
  time_limit_s: float | None = None,
  stop_fn: Callable[[Metrics], bool] | None = None,
  status_fn: Callable[[str], None] | None = None,
  profile_dir: str | None = None,
  profile_trace_epochs: int = 2,
) -> tuple[Callable[..., Callable], AgentParams, Metrics]:
  """Trains hybrid SAC on `env`; returns `(make_policy, params, metrics)` (Brax style).

  Give `num_epochs`, or `num_env_steps` (low-level control steps over all envs, prefill
  included). `progress_fn(env_steps, metrics)` runs after every epoch; `eval_fn(params, epoch)`
  every `eval_every` epochs and after the last (its dict is merged into the metrics);
  `checkpoint_fn(epoch, env_steps, params)` every `checkpoint_every` epochs and at the end.
  Both default to `config.eval_every_env_steps` in whole epochs. `config` defaults to the
  `fast` preset; `make_policy(params, deterministic=False)` gives `policy(obs, key)`.
  The other arguments (non-finite losses, whole-state checkpoints and resume, replicas, early
  stops, start-up phases, profiling) are described in the module docstring, "train's options".
  """
  config = config or get_config()
  plan = _plan(
    env, config, num_envs, num_epochs, num_env_steps, eval_every, checkpoint_every,
    max_devices_per_host,
  )  # fmt: skip
  hooks = _Hooks(
    progress_fn, eval_fn, checkpoint_fn, state_checkpoint_fn, stop_fn,
    status_fn or (lambda phase: None), time_limit_s, stop_on_nonfinite,
  )  # fmt: skip
  replicas, seeds, rep_info = _replica_setup(env, seed, replica_info, replica_seeds)
  replicated = replicas is not None
  networks = make_networks(env, config)
  programs = _make_programs(env, config, plan, networks, tuple(rep_info), restore_params)
  pmap = functools.partial(jax.pmap, axis_name=AXIS, devices=plan.local_devices)
  # Replicas: a vmap over the leading replica axis inside the pmap (collectives over 'i' stay
  # per replica). Each device holds [G, ...] of everything. Under vmap the rollout's
  # "reset only if any env is done" cond becomes a select, so resets are computed every
  # control step (about one forward pass against a control step's substeps).
  rep = jax.vmap if replicated else (lambda f: f)
  rep_learn = functools.partial(jax.vmap, in_axes=(0, None)) if replicated else (lambda f: f)
  if replicated:
    keys = jnp.stack([jax.random.PRNGKey(s) for s in seeds])
    info0 = {k: jnp.stack([jnp.asarray(v)] * plan.local_count) for k, v in rep_info.items()}
  else:
    keys, info0 = jax.random.PRNGKey(seed), {}
  hooks.status("init")
  ts = pmap(rep(programs.init_local))(jnp.stack([keys] * plan.local_count), info0)

  env_steps, start_epoch, start, prefill_stats = 0, 0, time.time(), None
  if restore_state_fn is not None:
    restored, env_steps = restore_state_fn(jax.device_get(ts))
    ts = jax.tree.map(lambda new, old: jax.device_put(new, old.sharding), restored, ts)
    start_epoch = int(np.asarray(restored.epoch).reshape(-1)[0])
  # `learn` is broadcast (not mapped): under the replicas' vmap the cond stays a cond.
  epoch_program = pmap(rep_learn(programs.training_epoch), in_axes=(0, None), donate_argnums=(0,))
  if restore_state_fn is None and plan.prefill_steps > 0:
    hooks.status("prefill")
    # Not fetched here: dispatch is asynchronous, so the prefill runs on the device while the
    # first epoch's program is traced (a start-up overlap of seconds on a CPU).
    if _prefill_by_epochs(plan):
      ts, prefill_stats = _prefill_by_epoch_program(ts, plan, epoch_program)
    else:
      ts, prefill_stats = pmap(rep(programs.prefill), donate_argnums=(0,))(ts)
    env_steps += plan.prefill_env_steps
  prof = profile_lib.make_profiler(profile_dir, profile_trace_epochs)
  learn = jnp.asarray(True)

  def epoch_fn(ts: TrainingState) -> tuple[TrainingState, Metrics]:
    return epoch_program(ts, learn)

  ts, last_good, metrics = _epoch_loop(
    epoch_fn, ts, plan, hooks, prof, start_epoch=start_epoch, env_steps=env_steps,
    prefill_stats=prefill_stats, replicas=replicas, start=start,
  )  # fmt: skip
  if prof.enabled:
    chunks = {
      "rollout_chunk": pmap(rep(programs.rollout_chunk), donate_argnums=(0,)),
      "update_chunk": pmap(rep(programs.update_chunk), donate_argnums=(0,)),
      "sample_chunk": pmap(rep(programs.sample_chunk)),
    }
    prof.finish(chunks, ts, _profile_sizes(config, plan, num_envs, replicas, programs.row_size))
  return make_policy_factory(networks), jax.device_get(last_good), metrics


def _update_if(
  learn: jax.Array, update_chunk: Callable, ts: TrainingState
) -> tuple[TrainingState, Metrics]:
  """`update_chunk(ts)` if `learn`, else `ts` and zeros for its metrics: the epoch program's
  rollouts alone (the prefill), by a cond that runs one branch, so the prefill reuses the epoch
  program instead of compiling the rollout a second time (its MJX step is most of a CPU
  start-up's XLA time). The key is split only by the branch that runs, so the prefill's key
  sequence is the standalone prefill's; its floats are not always (compiled inside the epoch
  program: Door's first epoch differs at 1e-7, session 34)."""
  shapes = jax.eval_shape(update_chunk, ts)[1]

  def skip_update(ts: TrainingState) -> tuple[TrainingState, Metrics]:
    return ts, jax.tree.map(lambda s: jnp.zeros(s.shape, s.dtype), shapes)

  return jax.lax.cond(learn, update_chunk, skip_update, ts)


def _prefill_by_epochs(plan: _Plan) -> bool:
  """Whether the prefill is whole epochs' rollouts (then the epoch program runs it; else the
  prefill program of its own)."""
  return plan.prefill_steps % plan.rollout_steps == 0


def _prefill_by_epoch_program(
  ts: TrainingState, plan: _Plan, epoch_program: Callable
) -> tuple[TrainingState, Metrics]:
  """Fills the replay with `plan.prefill_steps` control steps of the initial policy by the epoch
  program with its updates off (no second compile of the rollout); returns the state and the
  device stats (`transitions`, summed over the calls)."""
  no_learn, transitions = jnp.asarray(False), None
  for _ in range(plan.prefill_steps // plan.rollout_steps):
    ts, stats = epoch_program(ts, no_learn)
    calls = stats["transitions"]
    transitions = calls if transitions is None else transitions + calls
  return ts, {"transitions": transitions}


def _profile_sizes(
  config: SACConfig, plan: _Plan, num_envs: int, replicas: int | None, row_size: int
) -> dict[str, Any]:
  """The epoch's sizes that `profile.json` records beside the timings."""
  return dict(
    num_envs=num_envs,
    replicas=replicas,
    num_chunks=config.num_chunks,
    steps_per_chunk=plan.steps_per_chunk,
    updates_per_chunk=plan.updates_per_chunk,
    updates_per_epoch=plan.updates_per_chunk * config.num_chunks,
    batch_size=config.batch_size,
    env_steps_per_epoch=plan.env_steps_per_epoch * (replicas or 1),
    replay_capacity=config.replay_capacity,
    replay_row_size=row_size,
  )


def make_policy_factory(
  networks: networks_lib.HybridSACNetworks,
) -> Callable[..., Callable[[jax.Array, jax.Array], tuple[jax.Array, dict]]]:
  """Brax-style `make_policy(params, deterministic=False) -> policy(obs, key)`.

  `params` is an `AgentParams` (or bare policy params). `extras['primitive']` is the chosen
  primitive index.
  """
  inference = networks_lib.make_inference_fn(networks)
  k = networks.num_primitives

  def make_policy(params: Any, deterministic: bool = False):
    policy_params = params.policy if isinstance(params, AgentParams) else params

    def policy(obs: jax.Array, key: jax.Array) -> tuple[jax.Array, dict]:
      action = inference(policy_params, obs, key, deterministic)
      return action, {"primitive": jnp.argmax(action[..., :k], axis=-1)}

    return policy

  return make_policy


def make_eval_fn(
  env: PrimitiveEnv,
  config: SACConfig,
  *,
  num_envs: int,
  num_control_steps: int,
  seed: int = 0,
  deterministic: bool = True,
  replica_info: Mapping[str, Any] | None = None,
  num_replicas: int | None = None,
) -> Callable[[AgentParams, int], dict[str, Any]]:
  """`acting.make_eval_fn` with the networks `train` builds for ``config`` (see there)."""
  return acting.make_eval_fn(
    env,
    make_networks(env, config),
    num_envs=num_envs,
    num_control_steps=num_control_steps,
    seed=seed,
    deterministic=deterministic,
    replica_info=replica_info,
    num_replicas=num_replicas,
  )


def profile_training(
  env: Any,
  config: Any,
  *,
  num_envs: int,
  profile_dir: str,
  num_epochs: int = 4,
  seed: int = 0,
  trace_epochs: int = 2,
  **train_kwargs: Any,
) -> dict[str, Any]:
  """Trains `num_epochs` epochs with `profile_dir` and returns the breakdown (profile.json)."""
  train(
    env,
    config,
    num_envs=num_envs,
    seed=seed,
    num_epochs=num_epochs,
    profile_dir=profile_dir,
    profile_trace_epochs=trace_epochs,
    **train_kwargs,
  )
  return profile_lib.read_profile(profile_dir)

"""Hybrid SAC losses, exactly MAPLE's `SACHybridTrainer.compute_loss`.

- Policy loss: exact expectation over primitives,
  `mean_b sum_k pi(k|s) [a_p log pi_p(theta_k|s,k) + a_s log pi(k|s) - min_i Q_i(s,[e_k,theta_k])]`
  with theta_k reparameterised from head k; gradients flow through pi(k|s) and theta_k.
- Critic target with a sampled next primitive:
  `y = r_scale r + gamma m (min_i Qtarg_i(s',[e_k',theta']) - a_p log pi_p' - a_s log pi_s')`,
  `m` the stored bootstrap mask; loss `sum_i mean_b (Q_i(s,a) - y)^2` (two `MSELoss`es).
- Temperatures (log alpha): `-log a_s E_pi[log pi_s + H_s]`, `-log a_p E_pi[log pi_p + H_p]`
  with the pi(k|s)-weighted expectations from the policy-loss sample (stop-gradient), so the
  alpha gradient needs no extra forward pass.

All losses use the pre-update parameters (MAPLE computes every loss, then steps each
optimiser). Randomness comes from one key per batch row, so a batch split over devices draws
exactly the noise the whole batch would draw on one device.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp

from impjax.agents import networks as networks_lib
from impjax.agents.types import Transition

Params = Any
Metrics = dict[str, jax.Array]


def alphas(log_alpha: dict[str, jax.Array]) -> tuple[jax.Array, jax.Array]:
  """(alpha_s, alpha_p), as constants for the policy and critic losses."""
  la = jax.lax.stop_gradient(log_alpha)
  return jnp.exp(la["s"]), jnp.exp(la["p"])


def entropy_targets(
  env_steps: jax.Array,
  *,
  num_primitives: int,
  param_size: int,
  schedule_env_steps: int,
  factor_s: float = 0.5,
  init_factor_s: float = 0.97,
  target_p: float | None = None,
  init_target_p: float = 0.0,
) -> tuple[jax.Array, jax.Array]:
  """MAPLE's schedule: (factor * log K, -P), with (0.97 log K, 0) for the first env steps."""
  log_k = jnp.log(float(num_primitives))
  later_p = -float(param_size) if target_p is None else float(target_p)
  early = env_steps < schedule_env_steps
  return (
    jnp.where(early, init_factor_s * log_k, factor_s * log_k),
    jnp.where(early, init_target_p, later_p),
  )


def head_noise(keys: jax.Array, num_primitives: int, param_size: int) -> jax.Array:
  """Standard normal noise `[B, K, P]` for every head, one key per row."""
  return jax.vmap(lambda k: jax.random.normal(k, (num_primitives, param_size)))(keys)


def make_losses(
  networks: networks_lib.HybridSACNetworks,
  *,
  discount: float,
  reward_scale: float = 1.0,
):
  """Returns `(actor_loss, critic_loss, alpha_loss)`; see the module docstring."""
  num_k, num_p = networks.num_primitives, networks.param_size
  policy_apply = networks.policy_network.apply
  q_apply = networks.q_network.apply

  def actor_loss(
    policy_params: Params,
    q_params: Params,
    log_alpha: dict[str, jax.Array],
    obs: jax.Array,
    keys: jax.Array,
  ) -> tuple[jax.Array, Metrics]:
    """Exact expectation over primitives; aux holds the entropy statistics for alpha."""
    alpha_s, alpha_p = alphas(log_alpha)
    logits, mean, log_std = policy_apply(policy_params, obs)  # [B,K], [B,K,P], [B,K,P]
    u = mean + jnp.exp(log_std) * head_noise(keys, num_k, num_p)
    theta = jnp.tanh(u)
    log_pi_p = networks_lib.tanh_gaussian_log_prob(u, mean, log_std)  # [B, K]
    log_pi_s = jax.nn.log_softmax(logits)  # [B, K]
    probs = jnp.exp(log_pi_s)
    primitives = jnp.broadcast_to(jnp.arange(num_k), logits.shape)
    actions = networks_lib.assemble_action(primitives, theta, num_k)  # [B, K, K+P]
    obs_k = jnp.broadcast_to(obs[:, None, :], (obs.shape[0], num_k, obs.shape[-1]))
    min_q = jnp.min(q_apply(q_params, obs_k, actions), axis=-1)  # [B, K]
    per_k = alpha_p * log_pi_p + alpha_s * log_pi_s - min_q
    loss = jnp.mean(jnp.sum(probs * per_k, axis=-1))
    sg = jax.lax.stop_gradient
    metrics = {
      "expected_log_pi_s": sg(jnp.mean(jnp.sum(probs * log_pi_s, axis=-1))),
      "expected_log_pi_p": sg(jnp.mean(jnp.sum(probs * log_pi_p, axis=-1))),
      "expected_q": sg(jnp.mean(jnp.sum(probs * min_q, axis=-1))),
    }
    return loss, metrics

  def critic_loss(
    q_params: Params,
    policy_params: Params,
    target_q_params: Params,
    log_alpha: dict[str, jax.Array],
    transitions: Transition,
    keys: jax.Array,
  ) -> tuple[jax.Array, Metrics]:
    alpha_s, alpha_p = alphas(log_alpha)
    q = q_apply(q_params, transitions.obs, transitions.action)  # [B, 2]
    logits, mean, log_std = policy_apply(policy_params, transitions.next_obs)
    next_k, next_theta, next_lps, next_lpp = jax.vmap(networks_lib.sample_policy)(
      logits, mean, log_std, keys
    )
    next_action = networks_lib.assemble_action(next_k, next_theta, num_k)
    next_q = jnp.min(q_apply(target_q_params, transitions.next_obs, next_action), axis=-1)
    soft_v = next_q - alpha_p * next_lpp - alpha_s * next_lps
    target = reward_scale * transitions.reward + discount * transitions.discount * soft_v
    target = jax.lax.stop_gradient(target)
    loss = jnp.sum(jnp.mean((q - target[:, None]) ** 2, axis=0))
    return loss, {"q_mean": jnp.mean(q), "q_target_mean": jnp.mean(target)}

  def alpha_loss(
    log_alpha: dict[str, jax.Array],
    expected_log_pi_s: jax.Array,
    expected_log_pi_p: jax.Array,
    target_entropy_s: jax.Array,
    target_entropy_p: jax.Array,
  ) -> jax.Array:
    sg = jax.lax.stop_gradient
    return -log_alpha["s"] * sg(expected_log_pi_s + target_entropy_s) - log_alpha["p"] * sg(
      expected_log_pi_p + target_entropy_p
    )

  return actor_loss, critic_loss, alpha_loss

"""Hybrid SAC networks (MAPLE's `PAMDPPolicy` and twin `ConcatMlp` critics) in flax.linen.

- Task policy: MLP -> K logits, clamped to +-10 (categorical over primitives).
- Parameter policy: K separate MLP heads, one per primitive, each giving mean and log_std
  (clamped to [-20, 2]) for all P = max_param_dim parameters; tanh-Gaussian. The heads are
  vectorised as one MLP with a leading head axis on every weight (`BatchedMLP`), so each
  primitive has its own weights but the K heads run as one batched matmul.
- Two Q nets on concat(obs, one_hot(k), params), vectorised the same way.

Action layout (MAPLE): a vector of length K + P in [-1, 1] whose first K entries are the
one-hot of the chosen primitive and the rest that primitive's tanh parameters.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp

LOGIT_LIMIT = 10.0
LOG_STD_MIN = -20.0
LOG_STD_MAX = 2.0

Params = Any
ActivationFn = Callable[[jax.Array], jax.Array]


@dataclasses.dataclass(frozen=True)
class FeedForwardNetwork:
  """An `init(key) -> params` / `apply(params, *inputs)` pair (as Brax's)."""

  init: Callable[..., Params]
  apply: Callable[..., Any]


class BatchedMLP(nn.Module):
  """`num_heads` independent MLPs evaluated together.

  Input `[..., d]` (shared by every head) or `[num_heads, ..., d]` (per head, with
  `per_head_input=True`); output `[num_heads, ..., out]`.
  """

  num_heads: int
  layer_sizes: Sequence[int]
  activation: ActivationFn = nn.relu
  final_init_scale: float | None = None  # uniform(+-scale) last layer (rlkit's `init_w`)
  per_head_input: bool = False
  # LayerNorm (per head, learned scale and offset) after every hidden layer's affine map, as
  # the critics of the large-batch off-policy learners (FastTD3, PQL): it bounds the features
  # when the replay ratio is high, which keeps Q (and so the temperatures) from running away.
  layer_norm: bool = False

  @nn.compact
  def __call__(self, x: jax.Array) -> jax.Array:
    # Fan-in/out over the last two axes only; the head axis is a batch axis.
    hidden_init = nn.initializers.lecun_uniform(in_axis=-2, out_axis=-1, batch_axis=(0,))
    shared = not self.per_head_input
    for i, size in enumerate(self.layer_sizes):
      last = i == len(self.layer_sizes) - 1
      init = hidden_init
      if last and self.final_init_scale is not None:
        s = self.final_init_scale
        init = lambda key, shape, dtype=jnp.float32, s=s: jax.random.uniform(
          key, shape, dtype, -s, s
        )
      kernel = self.param(f"kernel_{i}", init, (self.num_heads, x.shape[-1], size))
      bias_init = nn.initializers.zeros
      if last and self.final_init_scale is not None:
        bias_init = init
      bias = self.param(f"bias_{i}", bias_init, (self.num_heads, size))
      if shared:
        x = jnp.einsum("...i,hij->h...j", x, kernel)
        shared = False
      else:
        x = jnp.einsum("h...i,hij->h...j", x, kernel)
      head_shape = (self.num_heads,) + (1,) * (x.ndim - 2) + (size,)
      x = x + bias.reshape(head_shape)
      if not last:
        if self.layer_norm:
          scale = self.param(f"ln_scale_{i}", nn.initializers.ones, (self.num_heads, size))
          offset = self.param(f"ln_bias_{i}", nn.initializers.zeros, (self.num_heads, size))
          mean = jnp.mean(x, axis=-1, keepdims=True)
          var = jnp.var(x, axis=-1, keepdims=True)
          x = (x - mean) * jax.lax.rsqrt(var + 1e-6)
          x = x * scale.reshape(head_shape) + offset.reshape(head_shape)
        x = self.activation(x)
    return x


class HybridPolicyModule(nn.Module):
  """obs `[..., obs]` -> (logits `[..., K]`, mean `[..., K, P]`, log_std `[..., K, P]`)."""

  num_primitives: int
  param_size: int
  hidden_layer_sizes: Sequence[int]
  activation: ActivationFn = nn.relu
  final_init_scale: float = 1e-3

  @nn.compact
  def __call__(self, obs: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
    k, p = self.num_primitives, self.param_size
    logits = BatchedMLP(
      num_heads=1,
      layer_sizes=tuple(self.hidden_layer_sizes) + (k,),
      activation=self.activation,
      final_init_scale=self.final_init_scale,
      name="task",
    )(obs)[0]
    logits = jnp.clip(logits, -LOGIT_LIMIT, LOGIT_LIMIT)
    heads = BatchedMLP(
      num_heads=k,
      layer_sizes=tuple(self.hidden_layer_sizes) + (2 * p,),
      activation=self.activation,
      final_init_scale=self.final_init_scale,
      name="param",
    )(obs)  # [K, ..., 2P]
    heads = jnp.moveaxis(heads, 0, -2)  # [..., K, 2P]
    mean, log_std = heads[..., :p], heads[..., p:]
    return logits, mean, jnp.clip(log_std, LOG_STD_MIN, LOG_STD_MAX)


class QModule(nn.Module):
  """(obs `[..., obs]`, action `[..., K+P]`) -> Q `[..., n_critics]`."""

  hidden_layer_sizes: Sequence[int]
  n_critics: int = 2
  activation: ActivationFn = nn.relu
  final_init_scale: float = 1e-3
  layer_norm: bool = False

  @nn.compact
  def __call__(self, obs: jax.Array, action: jax.Array) -> jax.Array:
    x = jnp.concatenate([obs, action], axis=-1)
    q = BatchedMLP(
      num_heads=self.n_critics,
      layer_sizes=tuple(self.hidden_layer_sizes) + (1,),
      activation=self.activation,
      final_init_scale=self.final_init_scale,
      layer_norm=self.layer_norm,
      name="critics",
    )(x)[..., 0]
    return jnp.moveaxis(q, 0, -1)


@dataclasses.dataclass(frozen=True)
class HybridSACNetworks:
  """`policy_network.apply(params, obs) -> (logits, mean, log_std)`;
  `q_network.apply(params, obs, action) -> q[..., 2]`."""

  policy_network: FeedForwardNetwork
  q_network: FeedForwardNetwork
  num_primitives: int
  param_size: int
  observation_size: int

  @property
  def action_size(self) -> int:
    return self.num_primitives + self.param_size


def make_hybrid_sac_networks(
  observation_size: int,
  num_primitives: int,
  param_size: int,
  policy_hidden_layer_sizes: Sequence[int] = (256, 256),
  q_hidden_layer_sizes: Sequence[int] = (256, 256),
  activation: ActivationFn = nn.relu,
  final_init_scale: float = 1e-3,
  q_layer_norm: bool = False,
) -> HybridSACNetworks:
  """Builds MAPLE's networks for `num_primitives` primitives with `param_size` params each."""
  if num_primitives < 1 or param_size < 1:
    raise ValueError(f"need >=1 primitive and param, got {num_primitives}, {param_size}")
  policy_module = HybridPolicyModule(
    num_primitives=num_primitives,
    param_size=param_size,
    hidden_layer_sizes=tuple(policy_hidden_layer_sizes),
    activation=activation,
    final_init_scale=final_init_scale,
  )
  q_module = QModule(
    hidden_layer_sizes=tuple(q_hidden_layer_sizes),
    activation=activation,
    final_init_scale=final_init_scale,
    layer_norm=q_layer_norm,
  )
  dummy_obs = jnp.zeros((1, observation_size))
  dummy_action = jnp.zeros((1, num_primitives + param_size))
  policy = FeedForwardNetwork(
    init=lambda key: policy_module.init(key, dummy_obs),
    apply=policy_module.apply,
  )
  q = FeedForwardNetwork(
    init=lambda key: q_module.init(key, dummy_obs, dummy_action),
    apply=q_module.apply,
  )
  return HybridSACNetworks(policy, q, num_primitives, param_size, observation_size)


# --- tanh-Gaussian and categorical helpers -------------------------------------------------


def tanh_gaussian_log_prob(pre_tanh: jax.Array, mean: jax.Array, log_std: jax.Array) -> jax.Array:
  """log density of `tanh(u)`, u ~ N(mean, exp(log_std)), summed over the last axis."""
  z = (pre_tanh - mean) * jnp.exp(-log_std)
  normal_lp = -0.5 * z**2 - log_std - 0.5 * jnp.log(2.0 * jnp.pi)
  # log(1 - tanh(u)^2) = 2 (log 2 - u - softplus(-2u)), stable for large |u|.
  log_det = 2.0 * (jnp.log(2.0) - pre_tanh - jax.nn.softplus(-2.0 * pre_tanh))
  return jnp.sum(normal_lp - log_det, axis=-1)


def assemble_action(primitive: jax.Array, params: jax.Array, num_primitives: int) -> jax.Array:
  """MAPLE action `[one_hot(primitive), params]`."""
  one_hot = jax.nn.one_hot(primitive, num_primitives, dtype=params.dtype)
  return jnp.concatenate([one_hot, params], axis=-1)


def canonical_action(action: jax.Array, num_primitives: int) -> jax.Array:
  """Any MAPLE-layout action -> `[one_hot(argmax), params]` (what the critics see)."""
  primitive = jnp.argmax(action[..., :num_primitives], axis=-1)
  return assemble_action(primitive, action[..., num_primitives:], num_primitives)


def policy_noise(
  key: jax.Array, num_primitives: int, param_size: int
) -> tuple[jax.Array, jax.Array]:
  """(Gumbel `[K]`, standard normal `[P]`) noise for one `sample_from_noise` draw."""
  key_k, key_theta = jax.random.split(key)
  return (
    jax.random.gumbel(key_k, (num_primitives,)),
    jax.random.normal(key_theta, (param_size,)),
  )


def sample_from_noise(
  logits: jax.Array, mean: jax.Array, log_std: jax.Array, gumbel: jax.Array, eps: jax.Array
) -> tuple[jax.Array, jax.Array, jax.Array, jax.Array]:
  """k = argmax(logits + gumbel) ~ Cat(logits); theta = tanh(mean_k + std_k eps); one row.

  Returns (primitive, theta [P], log pi_s(k), log pi_p(theta | k)).
  """
  primitive = jnp.argmax(logits + gumbel)
  log_pi_s = jax.nn.log_softmax(logits)[primitive]
  m, ls = mean[primitive], log_std[primitive]
  u = m + jnp.exp(ls) * eps
  return primitive, jnp.tanh(u), log_pi_s, tanh_gaussian_log_prob(u, m, ls)


def sample_policy(
  logits: jax.Array, mean: jax.Array, log_std: jax.Array, key: jax.Array
) -> tuple[jax.Array, jax.Array, jax.Array, jax.Array]:
  """Samples k ~ Cat(logits), theta ~ tanhN(head k) for one unbatched row (see above)."""
  gumbel, eps = policy_noise(key, logits.shape[-1], mean.shape[-1])
  return sample_from_noise(logits, mean, log_std, gumbel, eps)


def make_inference_fn(
  networks: HybridSACNetworks,
) -> Callable[..., jax.Array]:
  """`policy(policy_params, obs, key, deterministic=False) -> action` in MAPLE layout.

  `obs` may be `[obs]` or `[B, obs]`. Deterministic: argmax primitive + tanh(mean).
  """
  k = networks.num_primitives

  def policy(
    policy_params: Params, obs: jax.Array, key: jax.Array, deterministic: bool = False
  ) -> jax.Array:
    logits, mean, log_std = networks.policy_network.apply(policy_params, obs)
    if deterministic:
      primitive = jnp.argmax(logits, axis=-1)
      theta = jnp.take_along_axis(mean, primitive[..., None, None], axis=-2)[..., 0, :]
      return assemble_action(primitive, jnp.tanh(theta), k)
    batch_shape = logits.shape[:-1]
    keys = jax.random.split(key, math.prod(batch_shape))
    flat = lambda x: x.reshape((-1,) + x.shape[len(batch_shape) :])
    primitive, theta, _, _ = jax.vmap(sample_policy)(flat(logits), flat(mean), flat(log_std), keys)
    action = assemble_action(primitive, theta, k)
    return action.reshape(batch_shape + action.shape[-1:])

  return policy

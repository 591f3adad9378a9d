"""Hybrid SAC losses against a tiny example worked out by hand in numpy (K=2, P=1).

The networks are replaced by tiny linear functions of the observation, so the expected values
follow from the MAPLE formulas alone; only the noise is taken from the public noise helpers.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from impjax.agents import losses, networks
from impjax.agents.types import Transition

K, P = 2, 1
GAMMA, REWARD_SCALE = 0.9, 2.0
LOG_ALPHA = {"s": jnp.float32(0.3), "p": jnp.float32(-0.5)}


def _policy_apply(params, obs):
  # obs [..., 1] -> logits [..., 2], mean/log_std [..., 2, 1]
  x = obs[..., :1]
  logits = x * params["wl"] + params["bl"]
  mean = (x * params["wm"] + params["bm"])[..., None]
  log_std = jnp.broadcast_to(params["ls"], mean.shape[:-2] + (K,))[..., None]
  return logits, mean, log_std


def _q_apply(params, obs, action):
  # Two linear critics on [obs, one_hot, theta] -> [..., 2]
  x = jnp.concatenate([obs, action], axis=-1)
  return x @ params["c"].T + params["d"]


POLICY = {
  "wl": jnp.array([0.7, -0.4]),
  "bl": jnp.array([0.1, 0.3]),
  "wm": jnp.array([0.5, -1.2]),
  "bm": jnp.array([0.2, 0.1]),
  "ls": jnp.array([-0.3, 0.2]),
}
Q = {"c": jnp.array([[0.5, 1.0, -0.5, 2.0], [0.3, 0.8, -0.2, 1.5]]), "d": jnp.array([0.1, -0.2])}
Q_TARGET = {
  "c": jnp.array([[0.4, 0.9, -0.3, 1.0], [0.6, 0.7, -0.1, 1.2]]),
  "d": jnp.array([0.0, 0.1]),
}

NETS = networks.HybridSACNetworks(
  policy_network=networks.FeedForwardNetwork(init=None, apply=_policy_apply),
  q_network=networks.FeedForwardNetwork(init=None, apply=_q_apply),
  num_primitives=K,
  param_size=P,
  observation_size=1,
)
OBS = jnp.array([[0.5], [-1.0]])
KEYS = jax.random.split(jax.random.PRNGKey(3), 2)


def _np(tree):
  return jax.tree.map(lambda x: np.asarray(x, np.float64), tree)


def _np_policy(p, obs):
  x = obs[:, :1]
  logits = x * p["wl"] + p["bl"]
  mean = x * p["wm"] + p["bm"]  # [B, K] (P = 1)
  log_std = np.broadcast_to(p["ls"], mean.shape)
  return logits, mean, log_std


def _log_softmax(z):
  z = z - z.max(-1, keepdims=True)
  return z - np.log(np.exp(z).sum(-1, keepdims=True))


def _tanh_normal_logp(u, mean, log_std):
  z = (u - mean) / np.exp(log_std)
  return -0.5 * z**2 - log_std - 0.5 * np.log(2 * np.pi) - np.log(1 - np.tanh(u) ** 2)


def _np_q(q, obs, one_hot, theta):
  x = np.concatenate([obs, one_hot, theta[:, None]], axis=-1)
  return x @ q["c"].T + q["d"]


def _expected_actor(policy_params):
  p, q = _np(policy_params), _np(Q)
  obs = np.asarray(OBS, np.float64)
  eps = np.asarray(losses.head_noise(KEYS, K, P), np.float64)[..., 0]  # [B, K]
  a_s, a_p = np.exp(0.3), np.exp(-0.5)
  logits, mean, log_std = _np_policy(p, obs)
  log_pi_s = _log_softmax(logits)
  probs = np.exp(log_pi_s)
  u = mean + np.exp(log_std) * eps
  theta = np.tanh(u)
  log_pi_p = _tanh_normal_logp(u, mean, log_std)
  total, e_s, e_p = 0.0, 0.0, 0.0
  for b in range(2):
    for k in range(K):
      one_hot = np.eye(K)[k][None]
      qs = _np_q(q, obs[b : b + 1], one_hot, theta[b, k : k + 1])[0]
      total += probs[b, k] * (a_p * log_pi_p[b, k] + a_s * log_pi_s[b, k] - qs.min())
      e_s += probs[b, k] * log_pi_s[b, k]
      e_p += probs[b, k] * log_pi_p[b, k]
  return total / 2, e_s / 2, e_p / 2


@pytest.fixture(scope="module")
def loss_fns():
  return losses.make_losses(NETS, discount=GAMMA, reward_scale=REWARD_SCALE)


def test_actor_loss_exact_expectation(loss_fns):
  actor_loss, _, _ = loss_fns
  loss, aux = jax.jit(actor_loss)(POLICY, Q, LOG_ALPHA, OBS, KEYS)
  expected, e_s, e_p = _expected_actor(POLICY)
  np.testing.assert_allclose(loss, expected, rtol=1e-5)
  np.testing.assert_allclose(aux["expected_log_pi_s"], e_s, rtol=1e-5)
  np.testing.assert_allclose(aux["expected_log_pi_p"], e_p, rtol=1e-5)


def test_actor_gradient_flows_through_probs_and_params(loss_fns):
  # d loss / d (logit and mean weights) by central differences of the numpy expectation.
  actor_loss, _, _ = loss_fns
  grads = jax.grad(lambda p: actor_loss(p, Q, LOG_ALPHA, OBS, KEYS)[0])(POLICY)
  h = 1e-4
  for name in ("wl", "bm", "ls"):
    for i in range(2):
      hi = {k: np.asarray(v, np.float64).copy() for k, v in POLICY.items()}
      lo = {k: v.copy() for k, v in hi.items()}
      hi[name][i] += h
      lo[name][i] -= h
      fd = (_expected_actor(hi)[0] - _expected_actor(lo)[0]) / (2 * h)
      np.testing.assert_allclose(grads[name][i], fd, rtol=2e-3, atol=1e-4)


def test_critic_loss_sampled_next_primitive(loss_fns):
  _, critic_loss, _ = loss_fns
  transitions = Transition(
    obs=jnp.array([[0.2], [-0.6]]),
    action=jnp.array([[0.0, 1.0, 0.4], [1.0, 0.0, -0.7]]),
    reward=jnp.array([1.0, 0.5]),
    next_obs=OBS,
    discount=jnp.array([1.0, 0.0]),  # the second row is a true terminal
  )
  loss, aux = jax.jit(critic_loss)(Q, POLICY, Q_TARGET, LOG_ALPHA, transitions, KEYS)
  # numpy: Q(s, a) per critic, sampled next primitive/params from the same noise.
  p, q, qt, tr = _np(POLICY), _np(Q), _np(Q_TARGET), _np(transitions)
  a_s, a_p = np.exp(0.3), np.exp(-0.5)
  q_pred = np.concatenate([tr.obs, tr.action], -1) @ q["c"].T + q["d"]  # [B, 2]
  logits, mean, log_std = _np_policy(p, tr.next_obs)
  targets = []
  for b in range(2):
    gumbel, eps = map(np.asarray, networks.policy_noise(KEYS[b], K, P))
    k = int(np.argmax(logits[b] + gumbel))
    u = mean[b, k] + np.exp(log_std[b, k]) * eps[0]
    lps = _log_softmax(logits[b : b + 1])[0, k]
    lpp = _tanh_normal_logp(u, mean[b, k], log_std[b, k])
    qn = _np_q(qt, tr.next_obs[b : b + 1], np.eye(K)[k][None], np.array([np.tanh(u)]))[0]
    soft_v = qn.min() - a_p * lpp - a_s * lps
    targets.append(REWARD_SCALE * tr.reward[b] + GAMMA * tr.discount[b] * soft_v)
  y = np.array(targets)
  expected = ((q_pred[:, 0] - y) ** 2).mean() + ((q_pred[:, 1] - y) ** 2).mean()
  np.testing.assert_allclose(loss, expected, rtol=1e-5)
  np.testing.assert_allclose(aux["q_target_mean"], y.mean(), rtol=1e-5)
  # The terminal row's target is the scaled reward alone.
  assert abs(y[1] - REWARD_SCALE * 0.5) < 1e-12


def test_alpha_losses_and_entropy_schedule(loss_fns):
  _, _, alpha_loss = loss_fns
  t_s, t_p = losses.entropy_targets(
    jnp.int32(0), num_primitives=K, param_size=P, schedule_env_steps=200
  )
  np.testing.assert_allclose([t_s, t_p], [0.97 * np.log(2), 0.0], rtol=1e-6)
  t_s, t_p = losses.entropy_targets(
    jnp.int32(200), num_primitives=K, param_size=P, schedule_env_steps=200
  )
  np.testing.assert_allclose([t_s, t_p], [0.5 * np.log(2), -1.0], rtol=1e-6)

  _, e_s, e_p = _expected_actor(POLICY)
  value, grads = jax.value_and_grad(alpha_loss)(LOG_ALPHA, e_s, e_p, t_s, t_p)
  np.testing.assert_allclose(value, -0.3 * (e_s + t_s) + 0.5 * (e_p + t_p), rtol=1e-5)
  # Entropy below target (e_s + t_s > 0) must raise alpha: gradient is -(E log pi + target).
  np.testing.assert_allclose(grads["s"], -(e_s + t_s), rtol=1e-5)
  np.testing.assert_allclose(grads["p"], -(e_p + t_p), rtol=1e-5)


def test_tanh_log_prob_matches_naive_formula():
  u = jnp.array([[-1.5, 0.2, 2.0]])
  m, ls = jnp.array([[0.1, -0.3, 0.5]]), jnp.array([[-0.2, 0.4, -1.0]])
  got = networks.tanh_gaussian_log_prob(u, m, ls)
  want = _tanh_normal_logp(*(np.asarray(x, np.float64) for x in (u, m, ls))).sum(-1)
  np.testing.assert_allclose(got, want, rtol=1e-5)

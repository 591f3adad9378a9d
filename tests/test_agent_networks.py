"""The critics' LayerNorm option against a numpy forward pass."""

import jax
import jax.numpy as jnp
import numpy as np

from impjax.agents import networks


def test_layer_norm_critic_matches_numpy():
  nets = networks.make_hybrid_sac_networks(3, 2, 2, (8,), (5, 4), q_layer_norm=True)
  params = nets.q_network.init(jax.random.PRNGKey(0))
  p = jax.tree.map(np.asarray, params)["params"]["critics"]
  # Perturb the LayerNorm scales/offsets so the test sees them.
  rng = np.random.default_rng(0)
  for k in list(p):
    if k.startswith("ln_"):
      p[k] = p[k] + rng.normal(size=p[k].shape).astype(np.float32)
  params = {"params": {"critics": p}}
  obs = rng.normal(size=(6, 3)).astype(np.float32)
  action = rng.uniform(-1, 1, size=(6, 4)).astype(np.float32)
  got = np.asarray(nets.q_network.apply(params, jnp.asarray(obs), jnp.asarray(action)))

  def head(h):
    x = np.concatenate([obs, action], -1)
    for i in range(3):
      x = x @ p[f"kernel_{i}"][h] + p[f"bias_{i}"][h]
      if i < 2:
        x = (x - x.mean(-1, keepdims=True)) / np.sqrt(x.var(-1, keepdims=True) + 1e-6)
        x = np.maximum(x * p[f"ln_scale_{i}"][h] + p[f"ln_bias_{i}"][h], 0.0)
    return x[:, 0]

  want = np.stack([head(0), head(1)], -1)
  np.testing.assert_allclose(got, want, rtol=1e-4, atol=1e-5)
  # Without the option there are no LayerNorm parameters (old checkpoints keep loading).
  plain = networks.make_hybrid_sac_networks(3, 2, 2, (8,), (5, 4)).q_network.init(
    jax.random.PRNGKey(0)
  )
  assert not any(k.startswith("ln_") for k in plain["params"]["critics"])

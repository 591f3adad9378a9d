"""SACConfig presets and epoch sizing."""

import pytest

from impjax.agents import config


def test_paper_preset_matches_the_paper_tables():
  c = config.get_config("paper")
  assert c.policy_hidden_layer_sizes == c.q_hidden_layer_sizes == (512, 512)
  assert c.policy_learning_rate == c.q_learning_rate == c.alpha_learning_rate == 3e-5
  assert (c.batch_size, c.tau, c.discount, c.replay_capacity) == (1024, 1e-3, 0.99, 1_000_000)
  assert (c.updates_per_epoch, c.entropy_schedule_epochs) == (1000, 200)
  assert c.rollout_steps(num_envs=1) == 3000 and c.rollout_steps(num_envs=7) == 429
  assert c.prefill_steps(num_envs=1) == 30_000


def test_fast_is_the_default_and_overrides_apply():
  assert config.get_config() == config.fast() == config.SACConfig()
  c = config.get_config("fast", batch_size=256, num_chunks=3, rollout_steps_per_env=10)
  assert c.batch_size == 256
  assert c.rollout_steps(num_envs=4096) == 12  # rounded up to a multiple of the chunks
  with pytest.raises(ValueError, match="valid"):
    config.get_config("nope")


def test_max_alpha_caps_both_temperatures():
  """One SGD step whose alpha gradient raises both temperatures, with and without the cap."""
  import jax
  import jax.numpy as jnp
  import numpy as np

  from impjax.agents import networks, train
  from impjax.agents.types import Transition

  nets = networks.make_hybrid_sac_networks(3, 3, 2, (8,), (8,))
  ks = jax.random.split(jax.random.PRNGKey(1), 4)
  batch = Transition(
    obs=jax.random.normal(ks[0], (4, 3)),
    action=networks.assemble_action(jnp.array([0, 1, 2, 0]), jnp.zeros((4, 2)), 3),
    reward=jnp.ones((4,)),
    next_obs=jax.random.normal(ks[1], (4, 3)),
    discount=jnp.ones((4,)),
  )
  # Entropy targets far above what the policy has: the temperature loss pushes log alpha up.
  base = config.fast().replace(
    target_entropy_factor_s=3.0, init_target_entropy_factor_s=3.0, target_entropy_p=50.0,
    init_target_entropy_p=50.0, batch_size=4,
  )  # fmt: skip

  def log_alpha_after_step(cfg):
    learner = train.init_learner(nets, cfg, jax.random.PRNGKey(0))
    step = train.make_sgd_step(nets, cfg, axis_name=None)
    learner, _ = step(learner, batch, jax.random.PRNGKey(2), jnp.int32(0))
    return {k: float(v) for k, v in learner.log_alpha.items()}

  free = log_alpha_after_step(base)
  # Adam's first step moves each log alpha by its learning rate.
  np.testing.assert_allclose([free["s"], free["p"]], [3e-4, 3e-4], rtol=1e-3)
  assert log_alpha_after_step(base.replace(max_alpha=1.0)) == {"s": 0.0, "p": 0.0}
  assert log_alpha_after_step(base.replace(max_alpha=2.0)) == free  # cap not reached
  with pytest.raises(ValueError, match="max_alpha"):
    base.replace(max_alpha=0.0)

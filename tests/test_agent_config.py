"""SACConfig presets and epoch sizing."""

import numpy as np
import pytest

from impjax.agents import config


def test_paper_preset_matches_the_paper_tables():
  c = config.get_config("paper")
  assert c.policy_hidden_layer_sizes == c.q_hidden_layer_sizes == (512, 512)
  assert c.policy_learning_rate == c.q_learning_rate == c.alpha_learning_rate == 3e-5
  assert (c.batch_size, c.tau, c.discount, c.replay_capacity) == (1024, 1e-3, 0.99, 1_000_000)
  assert (c.updates_per_epoch, c.entropy_schedule_env_steps) == (1000, 630_000)
  assert c.eval_every_env_steps == 3000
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


@pytest.mark.parametrize("num_envs", [16, 64])
def test_entropy_schedule_and_eval_cadence_are_in_env_steps(num_envs):
  """The high-entropy phase ends at the same env step whatever num_envs (toy env, no MJX)."""
  from envs_mjx import toy as toy_env
  from impjax.agents import train

  cfg = config.fast().replace(
    policy_hidden_layer_sizes=(8,),
    q_hidden_layer_sizes=(8,),
    batch_size=16,
    replay_capacity=4096,
    rollout_steps_per_env=4,
    num_chunks=1,
    updates_per_epoch=1,
    prefill_env_steps=64,
    entropy_schedule_env_steps=512,
    eval_every_env_steps=256,
  )
  seen, evals = [], []
  train.train(
    toy_env.ToyPrimitiveEnv(),
    cfg,
    num_envs=num_envs,
    num_env_steps=1024,
    progress_fn=lambda steps, m: seen.append((steps, m["training/target_entropy_s"])),
    eval_fn=lambda params, epoch: evals.append(epoch) or {},
  )
  per_epoch = 4 * num_envs
  early, late = 0.97 * np.log(3), 0.5 * np.log(3)
  for steps, target in seen:
    start = steps - per_epoch  # the epoch's SGD steps see the env steps at its start
    np.testing.assert_allclose(target, early if start < 512 else late, rtol=1e-6)
  targets = np.array([t for _, t in seen])
  assert np.isclose(targets, early).any() and np.isclose(targets, late).any()
  # Evals every 256 env steps in whole epochs (and after the last).
  every = round(256 / per_epoch)
  assert evals[:-1] == list(range(every, len(seen) + 1, every))[: len(evals) - 1]


def test_cpu_preset_and_auto():
  c = config.get_config("cpu")
  assert (c.updates_per_epoch, c.batch_size, c.prefill_env_steps) == (128, 256, 4096)
  assert c.q_layer_norm and c.max_alpha is None  # LayerNorm critics, no temperature cap
  # This test process runs JAX on the CPU.
  assert config.auto_preset() == "cpu" and config.get_config("auto") == c

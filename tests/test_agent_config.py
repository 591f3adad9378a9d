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

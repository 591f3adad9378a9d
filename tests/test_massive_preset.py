"""The `massive` preset (thousands of envs on a GPU): its recipe, and a tiny toy-env run."""

import jax
import numpy as np

from envs_mjx import toy as toy_env
from impjax.agents import config, train


def test_massive_preset_loads_with_the_anchor_recipe():
  c = config.get_config("massive")
  assert c == config.massive() == config.PRESETS["massive"]()
  assert c.q_layer_norm and c.batch_size == 8192
  assert c.updates_per_epoch == 128 and c.rollout_steps(num_envs=4096) == 16
  # 8 SGD steps per vector control step, interleaved in chunks of 2 control steps.
  assert c.updates_per_epoch / c.rollout_steps(4096) == 8 and c.updates_per_chunk() == 16
  assert c.replay_capacity >= 4 * config.fast().replay_capacity
  assert c.prefill_env_steps >= c.batch_size and c.entropy_schedule_env_steps > c.prefill_env_steps
  assert c.policy_learning_rate == config.fast().policy_learning_rate  # the learning rates kept


def test_tiny_toy_training_with_the_massive_preset():
  env = toy_env.ToyPrimitiveEnv()
  cfg = config.get_config(
    "massive",
    batch_size=64,
    replay_capacity=4096,
    prefill_env_steps=256,
    policy_hidden_layer_sizes=(16,),
    q_hidden_layer_sizes=(16,),
  )
  _, params, metrics = train.train(env, cfg, num_envs=16, num_epochs=2)
  assert metrics["training/epoch"] == 2
  assert metrics["training/env_steps"] == 256 + 2 * 16 * 16
  assert np.isfinite(metrics["training/critic_loss"])
  names = {str(p) for p, _ in jax.tree_util.tree_flatten_with_path(params.q)[0]}
  assert any("ln_scale" in n for n in names), names  # LayerNorm critics

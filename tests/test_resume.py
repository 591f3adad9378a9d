"""An interrupted run resumed from its full-state checkpoint ends exactly where an
uninterrupted run ends (same params), so nothing is lost."""

import jax
import numpy as np

from envs_mjx import toy as toy_env
from impjax import checkpoint
from impjax.agents import config, train

ENV = toy_env.ToyPrimitiveEnv()
CFG = config.fast().replace(
  policy_hidden_layer_sizes=(32, 32),
  q_hidden_layer_sizes=(32, 32),
  batch_size=64,
  replay_capacity=4_096,
  rollout_steps_per_env=4,
  updates_per_epoch=8,
  num_chunks=2,
  prefill_env_steps=256,
  entropy_schedule_env_steps=128,
)
N = 16


def _flat(params):
  return np.concatenate([np.ravel(x) for x in jax.tree.leaves(jax.device_get(params))])


def test_resume_reproduces_uninterrupted_run(tmp_path):
  _, full, _ = train.train(ENV, CFG, num_envs=N, seed=3, num_epochs=4)

  run_dir = str(tmp_path)

  def save_state(epoch, env_steps, state):
    checkpoint.save_tree(run_dir, "checkpoints", epoch, {"state": state, "env_steps": env_steps})

  # "Interrupted" after 2 of 4 epochs: a first run that only got that far.
  train.train(
    ENV, CFG, num_envs=N, seed=3, num_epochs=2, state_checkpoint_fn=save_state, checkpoint_every=2
  )
  step = checkpoint.latest_step(run_dir)
  assert step == 2

  def restore(like):
    tree = checkpoint.restore_tree(run_dir, "checkpoints", step, {"state": like, "env_steps": 0})
    return tree["state"], int(tree["env_steps"])

  steps = []
  _, resumed, metrics = train.train(
    ENV,
    CFG,
    num_envs=N,
    seed=3,
    num_epochs=4,
    restore_state_fn=restore,
    progress_fn=lambda s, m: steps.append(m["training/epoch"]),
  )
  assert steps == [3, 4]  # only the remaining epochs ran
  np.testing.assert_allclose(_flat(resumed), _flat(full), rtol=1e-5, atol=1e-6)

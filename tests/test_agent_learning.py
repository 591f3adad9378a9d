"""End-to-end: hybrid SAC learns the toy env's rewarded primitive and parameter range.

Only primitive 2 with |theta_0 - 0.5| < 0.15 pays, so a uniform random policy picks the right
primitive 1/3 of the time and lands both conditions ~5% of the time.
"""

import jax
import numpy as np
import pytest

from envs_mjx import toy as toy_env
from impjax.agents import config, train

ENV = toy_env.ToyPrimitiveEnv()
CFG = config.fast().replace(
  policy_hidden_layer_sizes=(64, 64),
  q_hidden_layer_sizes=(64, 64),
  policy_learning_rate=1e-3,
  q_learning_rate=1e-3,
  alpha_learning_rate=1e-3,
  batch_size=256,
  replay_capacity=20_000,
  rollout_steps_per_env=8,
  updates_per_epoch=64,
  num_chunks=2,
  prefill_env_steps=2_000,
  entropy_schedule_env_steps=7_168,  # prefill 2,048 + 5 epochs of 1,024
  discount=0.5,
)
EPOCHS = 35


@pytest.fixture(scope="module")
def trained():
  history = []
  eval_fn = train.make_eval_fn(ENV, CFG, num_envs=256, num_control_steps=ENV.horizon + 3)
  make_policy, params, metrics = train.train(
    ENV,
    CFG,
    num_envs=128,
    seed=0,
    num_epochs=EPOCHS,
    progress_fn=lambda step, m: history.append((step, m)),
    eval_fn=eval_fn,
    eval_every=EPOCHS,
  )
  return make_policy, params, metrics, history


def _obs(n=2000):
  return jax.vmap(ENV.reset)(jax.random.split(jax.random.PRNGKey(123), n)).obs


def _hits(actions):
  a = np.asarray(actions)
  primitive = a[:, : ENV.num_primitives].argmax(1)
  in_range = np.abs(a[:, ENV.num_primitives] - ENV.target_param) < ENV.tolerance
  return primitive == ENV.rewarded_primitive, in_range


def test_deterministic_policy_finds_rewarded_primitive_and_param(trained):
  make_policy, params, _, _ = trained
  actions, extras = jax.jit(make_policy(params, deterministic=True))(_obs(), jax.random.PRNGKey(0))
  right_k, in_range = _hits(actions)
  assert right_k.mean() >= 0.95
  assert (right_k & in_range).mean() >= 0.95
  np.testing.assert_array_equal(
    np.asarray(extras["primitive"]), np.asarray(actions)[:, :3].argmax(1)
  )
  # MAPLE layout: exact one-hot then params in [-1, 1].
  a = np.asarray(actions)
  np.testing.assert_array_equal(a[:, :3].sum(1), 1.0)
  assert np.all(np.abs(a) <= 1.0)


def test_random_policy_is_far_from_it():
  a = jax.random.uniform(jax.random.PRNGKey(1), (2000, ENV.action_size), minval=-1, maxval=1)
  right_k, in_range = _hits(a)
  assert (right_k & in_range).mean() < 0.15


def test_training_metrics_and_eval(trained):
  _, params, metrics, history = trained
  assert len(history) == EPOCHS
  steps = [s for s, _ in history]
  assert steps == sorted(steps) and metrics["training/env_steps"] == steps[-1]
  assert metrics["training/nonfinite"] == 0.0
  assert metrics["training/transitions"] > 0
  # Eval ran once, deterministically, with the final params: every call pays (4 per episode).
  assert "eval/episode_success" in metrics and "eval/episode_success" not in history[0][1]
  assert metrics["eval/episode_success"] >= 0.95
  assert metrics["eval/episode_return"] >= 0.95 * ENV.horizon / 3
  # Training returns improved on the first epoch's (random-ish policy).
  assert metrics["training/episode_return"] > history[0][1]["training/episode_return"] + 1.0
  assert np.isfinite(float(params.log_alpha["s"])) and np.isfinite(float(params.log_alpha["p"]))


def test_prefill_transitions_reported_with_and_without_epochs(trained):
  # The prefill's stats are fetched after the first epoch is dispatched (start-up overlap);
  # they must still arrive, and also when the budget is the prefill alone.
  _, _, metrics, history = trained
  stored = metrics["prefill/transitions"]
  assert 0 < stored <= CFG.prefill_steps(128) * 128
  assert history[0][1]["prefill/transitions"] == stored
  small = CFG.replace(prefill_env_steps=256)
  _, _, only_prefill = train.train(ENV, small, num_envs=16, seed=0, num_epochs=0)
  assert 0 < only_prefill["prefill/transitions"] <= 256


def test_prefill_by_the_epoch_program_equals_its_own_program(monkeypatch):
  """The prefill runs the epoch program with its updates off (one compile of the rollout);
  it must leave the run as the standalone prefill program does: the same transitions, epoch
  count and replay, and the same params to float tolerance after the epochs that follow (its
  floats may differ from the standalone program's: compiled inside the epoch program)."""
  # The entropy phase ends after the first epoch: a prefill that counted as epochs would move it.
  small = CFG.replace(
    prefill_env_steps=256, entropy_schedule_env_steps=384, policy_hidden_layer_sizes=(16,),
    batch_size=32,
  )  # fmt: skip
  assert small.prefill_steps(16) % small.rollout_steps(16) == 0  # the epoch program's case
  _, by_epochs, m_epochs = train.train(ENV, small, num_envs=16, seed=4, num_epochs=2)
  monkeypatch.setattr(train, "_prefill_by_epochs", lambda plan: False)
  _, own, m_own = train.train(ENV, small, num_envs=16, seed=4, num_epochs=2)
  for a, b in zip(jax.tree.leaves(by_epochs), jax.tree.leaves(own), strict=True):
    np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-5, atol=1e-6)
  assert m_epochs["prefill/transitions"] == m_own["prefill/transitions"] > 0
  assert m_epochs["training/epoch"] == m_own["training/epoch"] == 2
  assert m_epochs["training/replay_size"] == m_own["training/replay_size"]

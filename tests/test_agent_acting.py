"""Control-step rollout: transitions emitted when primitives end, overruns dropped, resets fresh.

Also: the toy env's `step` equals control steps until the primitive ends, the evaluator's
first-episode bookkeeping, and `train` stopping on a non-finite loss.
"""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from envs_mjx import toy as toy_env
from impjax.agents import acting, config, networks, train

# Horizon 4, always primitive 2 (3 control steps): the first call ends at t=3 (valid), the
# second at t=6 > 4 (executed, transition dropped, episode over -> reset).
ENV = toy_env.ToyPrimitiveEnv(horizon=4)


def _scripted_policy(params, obs, key):
  n = obs.shape[0]
  theta0 = jnp.where(obs[:, 0] > 0, 0.5, -0.9)  # rewarded only for positive feature 0
  params_ = jnp.stack([theta0, jnp.zeros(n)], axis=1)
  return networks.assemble_action(jnp.full((n,), 2), params_, 3)


@pytest.fixture(scope="module")
def rollout_trace():
  n = 4
  step = jax.jit(lambda r, k: acting.control_step(ENV, _scripted_policy, None, r, k))
  r = acting.init_rollout(ENV, jax.random.split(jax.random.PRNGKey(0), n))
  obs0 = np.asarray(r.env_state.obs)
  trace = []
  for t in range(6):
    r, tr, mask, stats = step(r, jax.random.PRNGKey(100 + t))
    trace.append((jax.device_get(tr), np.asarray(mask), jax.device_get(stats), r))
  return obs0, trace


def test_transitions_emitted_only_when_primitive_ends(rollout_trace):
  obs0, trace = rollout_trace
  masks = np.stack([m for _, m, _, _ in trace])
  # Call 1 ends at control step 3 (index 2); call 2 overruns (dropped); then a new episode.
  np.testing.assert_array_equal(masks.any(1), [False, False, True, False, False, False])
  tr = trace[2][0]
  np.testing.assert_allclose(tr.obs, obs0)  # obs at the decision, not the latest
  np.testing.assert_allclose(tr.next_obs[:, 2], 3 / 4)  # time feature after 3 steps
  np.testing.assert_array_equal(tr.action[:, :3], np.tile([0, 0, 1], (4, 1)))
  np.testing.assert_allclose(tr.reward, (obs0[:, 0] > 0).astype(np.float32))
  np.testing.assert_array_equal(tr.discount, 1.0)  # MAPLE: terminals all false
  assert trace[2][2]["transitions"] == 4


def test_overrun_is_dropped_and_env_reset_fresh(rollout_trace):
  obs0, trace = rollout_trace
  _, mask, stats, r = trace[5]  # second call ends at t=6 > horizon
  assert not mask.any() and stats["dropped_transitions"] == 4 and stats["episodes"] == 4
  np.testing.assert_allclose(stats["episode_return_sum"], (obs0[:, 0] > 0).sum())
  s = r.env_state
  np.testing.assert_array_equal(np.asarray(s.data["t"]), 0)
  assert bool(np.all(s.info["needs_action"]))
  assert not np.allclose(np.asarray(s.obs)[:, :2], obs0[:, :2])  # freshly randomised
  np.testing.assert_array_equal(np.asarray(r.episode_return), 0.0)


def test_env_step_equals_control_steps():
  s0 = ENV.reset(jax.random.PRNGKey(5))
  action = jnp.array([0.0, 1.0, 0.0, 0.3, 0.0])  # primitive 1: two control steps
  s = jax.jit(ENV.step)(s0, action)
  c = ENV.control_step(ENV.control_step(s0, action), -action)  # second action is ignored
  assert int(s.data["t"]) == 2 and bool(s.info["primitive_done"])
  jax.tree.map(np.testing.assert_array_equal, s, c)


def test_evaluator_first_episode():
  nets = networks.make_hybrid_sac_networks(3, 3, 2, (8,), (8,))
  params = nets.policy_network.init(jax.random.PRNGKey(0))
  evaluate = acting.make_evaluator(ENV, nets, num_envs=5, num_control_steps=8)
  out = jax.device_get(evaluate(params, jax.random.PRNGKey(1)))
  assert np.all(out["finished"])
  assert np.all(out["episode_length"] >= ENV.horizon)
  seq = out["primitive_sequence"]
  np.testing.assert_array_equal((seq >= 0).sum(1), out["primitive_calls"])
  # The call count at the first success: positive exactly for successful episodes, within the
  # episode's calls (the toy env succeeds on the call that hits, so it ends a call).
  cut = out["calls_to_success"]
  np.testing.assert_array_equal(cut > 0, out["success"] > 0.5)
  assert np.all(cut <= out["primitive_calls"])
  # The stage of the toy: primitive 2 chosen in the episode (read from the sequences here).
  called = out["stages"]["rewarded_called"]
  np.testing.assert_array_equal(called, (seq == 2).any(1))
  assert np.all(called[out["success"] > 0.5])
  summary = acting.summarize_eval(out)
  assert summary["eval/finished_fraction"] == 1.0
  assert summary["eval/stage/rewarded_called"] == pytest.approx(called.mean())


def test_evaluator_final_fn_reads_the_state_that_ended_each_first_episode():
  # The toy counts control steps in data["t"] from 0 at reset: at the step that ends the first
  # episode it equals the episode's length, and later steps (the window runs past the horizon,
  # which varies with each env's last primitive) must not overwrite it.
  nets = networks.make_hybrid_sac_networks(3, 3, 2, (8,), (8,))
  params = nets.policy_network.init(jax.random.PRNGKey(0))
  evaluate = acting.make_evaluator(
    ENV,
    nets,
    num_envs=5,
    num_control_steps=12,
    final_fn=lambda s: {"t": s.data["t"]},
    trace_fn=lambda s, a, ns: (s.data["t"], ns.data["t"]),
  )
  out = jax.device_get(evaluate(params, jax.random.PRNGKey(1)))
  assert np.all(out["finished"])
  np.testing.assert_array_equal(out["final"]["t"], out["episode_length"])
  assert np.all(out["final"]["t"] < 12)
  # The trace is env-major, one entry per control step, read before and after each step.
  before, after = out["trace"]
  assert before.shape == after.shape == (5, 12)
  steps = np.arange(12)
  for i, n in enumerate(out["episode_length"]):
    np.testing.assert_array_equal(before[i, :n], steps[:n])
    np.testing.assert_array_equal(after[i, :n], steps[:n] + 1)


def test_evaluator_stage_is_reached_exactly_where_the_policy_calls_its_primitive():
  # One policy, the toy's stage moved to each primitive in turn: reached iff that primitive
  # is in the episode's sequence, so across the three both outcomes occur.
  nets = networks.make_hybrid_sac_networks(3, 3, 2, (8,), (8,))
  params = nets.policy_network.init(jax.random.PRNGKey(3))
  seen = set()
  for k in range(3):
    env = dataclasses.replace(ENV, rewarded_primitive=k)
    evaluate = acting.make_evaluator(env, nets, num_envs=6, num_control_steps=8)
    out = jax.device_get(evaluate(params, jax.random.PRNGKey(2)))
    called = out["stages"]["rewarded_called"]
    np.testing.assert_array_equal(called, (out["primitive_sequence"] == k).any(1))
    seen.update(called.tolist())
  assert seen == {True, False}


@dataclasses.dataclass(frozen=True)
class _NanRewardEnv(toy_env.ToyPrimitiveEnv):
  def control_step(self, state, action):
    s = super().control_step(state, action)
    return s.replace(reward=s.reward * jnp.nan)


def test_nonfinite_loss_stops_training():
  cfg = config.fast().replace(
    policy_hidden_layer_sizes=(8,),
    q_hidden_layer_sizes=(8,),
    batch_size=16,
    replay_capacity=512,
    rollout_steps_per_env=4,
    updates_per_epoch=2,
    num_chunks=1,
    prefill_env_steps=32,
  )
  seen = []
  with pytest.raises(train.NonFiniteLossError) as err:
    train.train(
      _NanRewardEnv(), cfg, num_envs=8, num_epochs=3, progress_fn=lambda s, m: seen.append(m)
    )
  assert err.value.epoch == 1 and seen[-1]["training/nonfinite"] > 0
  leaves = jax.tree.leaves(err.value.params.policy)
  assert all(np.all(np.isfinite(np.asarray(x))) for x in leaves)  # last good params

"""`envs_mjx.wrappers`: the batch with auto-reset and persistent info (toy env, no physics).

Expectations are independent of the wrapper's code: an env whose episode ends must come back
equal to a fresh `env.reset` from the wrapper's key split, except for the persistent info it
had; the other envs must be exactly the stepped ones.
"""

import jax
import jax.numpy as jnp
import numpy as np

from envs_mjx import toy, wrappers

ENV = toy.ToyPrimitiveEnv(horizon=2, durations=(1, 1, 1))
N = 4


def _step_until_some_done(batch, state):
  action = jnp.zeros((N, ENV.action_size)).at[:, 0].set(1.0)
  for i in range(8):
    stepped, continued, done = batch.step(state, action, jax.random.PRNGKey(100 + i))
    if bool(jnp.any(done)):
      return state, stepped, continued, done, jax.random.PRNGKey(100 + i)
    state = continued
  raise AssertionError("no episode ended in 8 control steps of a horizon-2 env")


def test_ended_episodes_restart_fresh_and_keep_persistent_info():
  batch = wrappers.AutoReset(ENV)
  state = batch.reset(jax.random.split(jax.random.PRNGKey(0), N))
  # Per-env gains set after reset, as a sweep does; env 0 keeps others' defaults.
  gains = jnp.array([0.0, 0.5, 1.0, 1.5], jnp.float32)
  state = state.replace(info={**state.info, "beta": gains})
  _, stepped, continued, done, key = _step_until_some_done(batch, state)
  fresh = jax.vmap(ENV.reset)(jax.random.split(key, N))
  done = np.asarray(done)
  expected_done = np.asarray(stepped.info["primitive_done"]) & (np.asarray(stepped.done) > 0.5)
  np.testing.assert_array_equal(done, expected_done)
  for leaf_c, leaf_f, leaf_s in zip(
    jax.tree.leaves(continued.data), jax.tree.leaves(fresh.data), jax.tree.leaves(stepped.data)
  ):
    np.testing.assert_array_equal(np.asarray(leaf_c)[done], np.asarray(leaf_f)[done])
    np.testing.assert_array_equal(np.asarray(leaf_c)[~done], np.asarray(leaf_s)[~done])
  np.testing.assert_array_equal(np.asarray(continued.obs)[done], np.asarray(fresh.obs)[done])
  # Persistent info survives the reset; the episode's own info is the fresh one.
  np.testing.assert_array_equal(np.asarray(continued.info["beta"]), np.asarray(gains))
  np.testing.assert_array_equal(
    np.asarray(continued.info["needs_action"])[done], np.asarray(fresh.info["needs_action"])[done]
  )


def test_keep_info_adds_to_the_envs_own_keys():
  assert wrappers.persistent_keys(ENV) == ("beta", "gamma")
  assert wrappers.persistent_keys(ENV, ("gamma", "t_extra")) == ("beta", "gamma", "t_extra")


def test_set_info_broadcasts_and_keeps_dtype():
  state = jax.vmap(ENV.reset)(jax.random.split(jax.random.PRNGKey(1), N))
  out = wrappers.set_info(state, {"gamma": 2})
  assert out.info["gamma"].dtype == state.info["gamma"].dtype
  np.testing.assert_array_equal(np.asarray(out.info["gamma"]), np.full(N, 2.0, np.float32))

"""Replay buffer: masked contiguous insertion with wrap-around, uniform sampling."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from impjax.agents import replay
from impjax.agents.types import Transition

insert = jax.jit(replay.insert)


def _rows(values):
  # Row i is [v, -v] so positions are easy to read back.
  v = np.asarray(values, np.float32)
  return jnp.asarray(np.stack([v, -v], axis=1))


def test_masked_insert_and_wrap_around():
  state = replay.init(capacity=5, row_size=2)
  # Keep 1 and 3 -> slots 0, 1.
  state = insert(state, _rows([1, 2, 3, 4]), jnp.array([True, False, True, False]))
  np.testing.assert_array_equal(state.data[:, 0], [1, 3, 0, 0, 0])
  assert int(state.insert_pos) == 2 and int(state.size) == 2

  # Keep 10, 11, 13 -> slots 2, 3, 4.
  state = insert(state, _rows([10, 11, 12, 13]), jnp.array([True, True, False, True]))
  np.testing.assert_array_equal(state.data[:, 0], [1, 3, 10, 11, 13])
  assert int(state.insert_pos) == 0 and int(state.size) == 5

  # Nothing kept: buffer unchanged.
  state = insert(state, _rows([7, 7, 7, 7]), jnp.zeros(4, bool))
  np.testing.assert_array_equal(state.data[:, 0], [1, 3, 10, 11, 13])
  assert int(state.insert_pos) == 0 and int(state.size) == 5

  # Keep 20, 22, 23 -> slots 0, 1, 2 (overwriting the oldest).
  state = insert(state, _rows([20, 21, 22, 23]), jnp.array([True, False, True, True]))
  np.testing.assert_array_equal(state.data[:, 0], [20, 22, 23, 11, 13])
  np.testing.assert_array_equal(state.data[:, 1], [-20, -22, -23, -11, -13])
  assert int(state.insert_pos) == 3 and int(state.size) == 5

  # Wrap across the end: 30, 31, 32 -> slots 3, 4, 0.
  state = insert(state, _rows([30, 31, 32, 33]), jnp.array([True, True, True, False]))
  np.testing.assert_array_equal(state.data[:, 0], [32, 22, 23, 30, 31])
  assert int(state.insert_pos) == 1 and int(state.size) == 5


def test_insert_rejects_oversized_batches():
  state = replay.init(capacity=3, row_size=2)
  with pytest.raises(ValueError):
    replay.insert(state, _rows([1, 2, 3, 4]), jnp.ones(4, bool))
  with pytest.raises(ValueError):
    replay.insert(state, jnp.zeros((2, 3)), jnp.ones(2, bool))


def test_sample_returns_only_valid_rows():
  state = replay.init(capacity=100, row_size=2)
  state = insert(state, _rows(np.arange(1, 8)), jnp.array([1, 0, 1, 1, 0, 1, 1], bool))
  assert int(state.size) == 5
  rows = np.asarray(jax.jit(replay.sample, static_argnums=2)(state, jax.random.PRNGKey(0), 4000))
  assert set(rows[:, 0].tolist()) == {1.0, 3.0, 4.0, 6.0, 7.0}  # never an empty (0) slot
  # Roughly uniform: each valid row ~ 1/5 of the draws.
  counts = np.unique(rows[:, 0], return_counts=True)[1]
  assert counts.min() > 0.15 * 4000 and counts.max() < 0.25 * 4000


def test_flattener_round_trip():
  example = Transition(
    obs=jnp.zeros(3),
    action=jnp.zeros(4),
    reward=jnp.zeros(()),
    next_obs=jnp.zeros(3),
    discount=jnp.zeros(()),
  )
  flatten, unflatten, row_size = replay.make_flattener(example)
  assert row_size == 3 + 4 + 1 + 3 + 1
  batch = jax.tree.map(
    lambda x: jax.random.normal(jax.random.PRNGKey(x.size), (6,) + x.shape), example
  )
  rows = flatten(batch)
  assert rows.shape == (6, row_size)
  back = unflatten(rows)
  jax.tree.map(np.testing.assert_array_equal, back, batch)

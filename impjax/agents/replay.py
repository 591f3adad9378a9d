"""On-device circular replay buffer of flattened float32 rows.

Unlike Brax's `UniformSamplingQueue`, insertion never rolls the buffer: the masked rows are
scattered to `(insert_pos + rank) % capacity` in one O(B) scatter, and masked-out rows get an
out-of-range index that `mode='drop'` discards. That keeps a full buffer as cheap to write as
an empty one and lets envs whose primitive has not finished contribute nothing.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import flax.struct
import jax
import jax.numpy as jnp
from jax.flatten_util import ravel_pytree


@flax.struct.dataclass
class ReplayState:
  """`data[capacity, row]`; `insert_pos` is the next write slot, `size` the valid rows."""

  data: jax.Array
  insert_pos: jax.Array
  size: jax.Array

  @property
  def capacity(self) -> int:
    return self.data.shape[-2]


def init(capacity: int, row_size: int, dtype: Any = jnp.float32) -> ReplayState:
  """An empty buffer of `capacity` rows of `row_size` entries."""
  if capacity <= 0 or row_size <= 0:
    raise ValueError(f"capacity and row_size must be positive, got {capacity}, {row_size}")
  return ReplayState(
    data=jnp.zeros((capacity, row_size), dtype),
    insert_pos=jnp.zeros((), jnp.int32),
    size=jnp.zeros((), jnp.int32),
  )


def insert(state: ReplayState, rows: jax.Array, mask: jax.Array) -> ReplayState:
  """Writes the rows where `mask` is set, contiguously from `insert_pos` (wrapping around).

  The order of the kept rows is preserved. `rows.shape[0]` may not exceed the capacity (two
  kept rows would otherwise race for one slot).
  """
  capacity, row_size = state.data.shape
  if rows.ndim != 2 or rows.shape[1] != row_size:
    raise ValueError(f"rows must be [B, {row_size}], got {rows.shape}")
  if rows.shape[0] > capacity:
    raise ValueError(f"cannot insert {rows.shape[0]} rows into a buffer of {capacity}")
  mask = mask.astype(bool)
  rank = jnp.cumsum(mask, dtype=jnp.int32) - 1
  # Index `capacity` is out of range: `mode='drop'` skips those rows.
  idx = jnp.where(mask, (state.insert_pos + rank) % capacity, capacity)
  data = state.data.at[idx].set(rows.astype(state.data.dtype), mode="drop")
  n = jnp.sum(mask, dtype=jnp.int32)
  return ReplayState(
    data=data,
    insert_pos=(state.insert_pos + n) % capacity,
    size=jnp.minimum(state.size + n, capacity),
  )


def sample(state: ReplayState, key: jax.Array, batch_size: int) -> jax.Array:
  """`batch_size` rows drawn uniformly (with replacement) from the `size` valid rows.

  The valid rows are always `[0, size)`: the buffer fills from slot 0 and, once full, every
  slot is valid. An empty buffer returns row 0 (zeros).
  """
  idx = jax.random.randint(key, (batch_size,), 0, jnp.maximum(state.size, 1))
  return jnp.take(state.data, idx, axis=0)


def make_flattener(
  example: Any,
) -> tuple[Callable[[Any], jax.Array], Callable[[jax.Array], Any], int]:
  """`(flatten, unflatten, row_size)` for pytrees shaped like one unbatched `example`.

  Both functions act on a leading batch axis: `flatten(tree[B, ...]) -> [B, row_size]` and
  `unflatten([B, row_size]) -> tree[B, ...]` (float32 rows, leaves cast back to their dtypes).
  """
  flat, unravel = ravel_pytree(jax.tree.map(lambda x: jnp.asarray(x, jnp.float32), example))
  dtypes = jax.tree.map(lambda x: jnp.asarray(x).dtype, example)

  def flatten(batch: Any) -> jax.Array:
    return jax.vmap(lambda t: ravel_pytree(jax.tree.map(lambda x: x.astype(jnp.float32), t))[0])(
      batch
    )

  def unflatten(rows: jax.Array) -> Any:
    tree = jax.vmap(unravel)(rows)
    return jax.tree.map(lambda x, d: x.astype(d), tree, dtypes)

  return flatten, unflatten, int(flat.shape[0])

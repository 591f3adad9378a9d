"""Batch wrappers for primitive envs (Brax's `envs/wrappers/training.py` is the model).

A trainer steps a whole batch of envs at once: `batched(env, method)` is `jit(vmap(env.method))`
(one per env object, so the programs that contain it share its trace), and `AutoReset` is the
batch with Brax's auto-reset: an env whose episode ended starts a new one from a fresh,
freshly randomised `reset` (Brax restores the first state instead; a primitive env's episodes
should differ), keeping the info entries that describe the env rather than the episode.

Persistent info: the keys an env lists in `persistent_info_keys` (e.g. the adaptive gains `beta`,
`gamma`) plus any a caller passes as `keep_info`; `set_info` writes them into a batch after a
reset, and `AutoReset` carries them over, so one batch can hold envs with different settings.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import jax
import jax.numpy as jnp

from envs_mjx.types import PrimitiveEnv, State


def batched(env: PrimitiveEnv, method: str) -> Callable:
  """`jit(vmap(env.<method>))`, one per env object.

  Nested inside the prefill, training-epoch and eval programs, the same jitted function is
  traced once and its jaxpr reused (JAX caches traces per function and input shapes): tracing
  MJX's step in Python costs seconds on a small CPU, every time a new program contains it.
  """
  cache = env.__dict__.setdefault("_impjax_batched", {})
  if method not in cache:
    cache[method] = jax.jit(jax.vmap(getattr(env, method)))
  return cache[method]


def select(pred: jax.Array, on_true: Any, on_false: Any) -> Any:
  """Per-env `where` over pytrees with a leading batch axis."""

  def sel(a, b):
    p = pred.reshape(pred.shape + (1,) * (b.ndim - 1))
    # Keep `on_false`'s dtype so both `lax.cond` branches agree even if reset and step differ.
    return jnp.where(p, a, b).astype(b.dtype)

  return jax.tree.map(sel, on_true, on_false)


def persistent_keys(env: PrimitiveEnv, keep_info: Sequence[str] = ()) -> tuple[str, ...]:
  """The env's `persistent_info_keys` plus `keep_info`, in order, without repeats."""
  return tuple(dict.fromkeys((*getattr(env, "persistent_info_keys", ()), *keep_info)))


def set_info(env_state: Any, values: Mapping[str, Any]) -> Any:
  """`env_state` (a batch) with `info[k]` set to `values[k]` for every env.

  Each value is broadcast to the batch and cast to the dtype the env uses for that key, so the
  state's structure, shapes and dtypes do not change (an unknown key raises `KeyError`).
  """
  if not values:
    return env_state
  info = dict(env_state.info)
  for k, v in values.items():
    old = info[k]
    info[k] = jnp.broadcast_to(jnp.asarray(v, old.dtype), old.shape)
  return env_state.replace(info=info)


def episode_done(state: State) -> jax.Array:
  """[N] bool: the episode ended (its primitive finished and the env says done)."""
  return state.info["primitive_done"].astype(bool) & (state.done > 0.5)


class AutoReset:
  """A batch of `env`s whose ended episodes restart from fresh resets (see the module doc)."""

  def __init__(self, env: PrimitiveEnv, keep_info: Sequence[str] = ()):
    self.env = env
    self.keep = persistent_keys(env, keep_info)

  def reset(self, keys: jax.Array) -> State:
    """One fresh env per key."""
    return batched(self.env, "reset")(keys)

  def step(self, state: State, action: jax.Array, key: jax.Array) -> tuple[State, State, jax.Array]:
    """One control step of the batch: `(stepped, continued, done)`.

    `stepped` is the batch right after the step (its rewards, metrics and final observations),
    `continued` the batch to step next (envs whose episode ended, `done`, replaced by fresh
    resets from `key`, their persistent info kept; computed only if any env is done).
    """
    stepped = batched(self.env, "control_step")(state, action)
    done = episode_done(stepped)

    def reset_done(s: State) -> State:
      fresh = self.reset(jax.random.split(key, done.shape[0]))
      if self.keep:
        fresh = fresh.replace(info={**fresh.info, **{k: s.info[k] for k in self.keep}})
      return select(done, fresh, s)

    continued = jax.lax.cond(jnp.any(done), reset_done, lambda s: s, stepped)
    return stepped, continued, done

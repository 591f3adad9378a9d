"""Bit-identical guard for structural refactors (issue #18): a fixed-seed tiny training epoch
and a 20-step env rollout on Lift must give exactly the arrays recorded before the refactor.

Record the reference once, on the commit before the change (`python tests/test_bit_identical.py
record /tmp/bitid/ref.npz`), then run this test with `IMPJAX_BITID_REF=/tmp/bitid/ref.npz`
(or `python tests/test_bit_identical.py check /tmp/bitid/ref.npz`). Without a reference file the
test is skipped: exact float equality only holds on the same machine, jaxlib and XLA flags, so a
reference cannot be committed as a portable fixture.
"""

from __future__ import annotations

import os
import sys

import numpy as np
import pytest

REF_ENV = "IMPJAX_BITID_REF"


def tiny_config():
  from impjax.agents import config

  return config.fast().replace(
    policy_hidden_layer_sizes=(16, 16),
    q_hidden_layer_sizes=(16, 16),
    batch_size=8,
    replay_capacity=64,
    rollout_steps_per_env=4,
    updates_per_epoch=4,
    num_chunks=1,
    prefill_env_steps=16,
    entropy_schedule_env_steps=16,
  )


def training_arrays() -> dict[str, np.ndarray]:
  """One epoch (4 envs x 4 control steps, 4 SGD steps) on Lift, seed 0: params + metrics."""
  import jax

  import envs_mjx
  from impjax.agents import train

  env = envs_mjx.make("lift")
  _, params, metrics = train.train(env, tiny_config(), num_envs=4, seed=0, num_epochs=1)
  out = {}
  for path, leaf in jax.tree_util.tree_flatten_with_path(params)[0]:
    out["params" + jax.tree_util.keystr(path)] = np.asarray(leaf)
  for k, value in metrics.items():
    # Timing metrics differ run to run by nature.
    if k.endswith(("sps", "time", "walltime")) or "time" in k:
      continue
    out["metrics/" + k] = np.asarray(value)
  return out


def rollout_arrays() -> dict[str, np.ndarray]:
  """20 `control_step`s of 4 Lift envs under fixed random actions: obs, reward, done, info."""
  import jax
  import jax.numpy as jnp

  import envs_mjx

  env = envs_mjx.make("lift")
  reset = jax.jit(jax.vmap(env.reset))
  step = jax.jit(jax.vmap(env.control_step))
  state = reset(jax.random.split(jax.random.PRNGKey(1), 4))
  actions = jax.random.uniform(jax.random.PRNGKey(2), (20, 4, env.action_size), minval=-1, maxval=1)
  out = {"obs0": np.asarray(state.obs)}
  for t in range(20):
    state = step(state, actions[t])
    out[f"obs{t + 1}"] = np.asarray(state.obs)
    out[f"reward{t + 1}"] = np.asarray(state.reward)
    out[f"done{t + 1}"] = np.asarray(state.done)
  for k, value in state.info.items():
    if isinstance(value, jnp.ndarray | np.ndarray):
      out["info/" + k] = np.asarray(value)
  for k, value in state.metrics.items():
    out["metrics/" + k] = np.asarray(value)
  out["qpos"] = np.asarray(state.data.qpos)
  out["qvel"] = np.asarray(state.data.qvel)
  return out


def all_arrays() -> dict[str, np.ndarray]:
  out = {"rollout/" + k: v for k, v in rollout_arrays().items()}
  out.update({"train/" + k: v for k, v in training_arrays().items()})
  return out


def compare(ref: dict[str, np.ndarray], new: dict[str, np.ndarray]) -> list[str]:
  """Names whose arrays differ (exact equality, NaN equal to NaN), or are missing/extra."""
  bad = sorted(set(ref) ^ set(new))
  for k in sorted(set(ref) & set(new)):
    a, b = ref[k], new[k]
    if a.shape != b.shape or a.dtype != b.dtype or not np.array_equal(a, b, equal_nan=True):
      bad.append(k)
  return bad


@pytest.mark.skipif(not os.environ.get(REF_ENV), reason=f"set {REF_ENV} to a recorded .npz")
def test_bit_identical_to_reference():
  ref = dict(np.load(os.environ[REF_ENV]))
  assert compare(ref, all_arrays()) == []


if __name__ == "__main__":
  mode, path = sys.argv[1], sys.argv[2]
  import impjax  # noqa: F401  (XLA flags before JAX starts)

  arrays = all_arrays()
  if mode == "record":
    np.savez(path, **arrays)
    print(f"recorded {len(arrays)} arrays to {path}")
  else:
    bad = compare(dict(np.load(path)), arrays)
    print(f"compared {len(arrays)} arrays: {'EXACT' if not bad else 'DIFFER: ' + str(bad)}")
    sys.exit(1 if bad else 0)

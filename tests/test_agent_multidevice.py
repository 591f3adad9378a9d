"""Data parallelism: an SGD step split over 2 (forced host) devices equals the 1-device step.

Runs in a subprocess because the device count is fixed when JAX starts.
"""

import os
import subprocess
import sys
import textwrap

SCRIPT = textwrap.dedent(
  """
  import jax
  import jax.numpy as jnp
  import numpy as np

  from envs_mjx import toy as toy_env

  from impjax.agents import config, networks, train
  from impjax.agents.types import Transition

  assert jax.local_device_count() == 2, jax.devices()
  cfg = config.fast().replace(
    policy_hidden_layer_sizes=(16, 16), q_hidden_layer_sizes=(16, 16), batch_size=8
  )
  nets = networks.make_hybrid_sac_networks(3, 3, 2, (16, 16), (16, 16))
  learner = train.init_learner(nets, cfg, jax.random.PRNGKey(0))
  ks = jax.random.split(jax.random.PRNGKey(1), 6)
  B = 8
  batch = Transition(
    obs=jax.random.normal(ks[0], (B, 3)),
    action=networks.assemble_action(
      jax.random.randint(ks[1], (B,), 0, 3), jax.random.uniform(ks[2], (B, 2), minval=-1), 3
    ),
    reward=jax.random.uniform(ks[3], (B,)),
    next_obs=jax.random.normal(ks[4], (B, 3)),
    discount=jnp.ones((B,)),
  )
  sgd = train.make_sgd_step(nets, cfg)

  def run(n):
    devs = jax.local_devices()[:n]
    f = jax.pmap(sgd, axis_name="i", devices=devs, in_axes=(0, 0, None, None))
    state = jax.tree.map(lambda x: jnp.stack([x] * n), learner)
    shard = jax.tree.map(lambda x: x.reshape((n, B // n) + x.shape[1:]), batch)
    out = []
    for step in range(2):
      state, metrics = f(state, shard, jax.random.PRNGKey(10 + step), jnp.int32(step))
      out.append(jax.device_get(metrics))
    return jax.device_get(state), out

  s1, m1 = run(1)
  s2, m2 = run(2)
  # Replicas stay identical on 2 devices.
  jax.tree.map(lambda x: np.testing.assert_array_equal(x[0], x[1]), s2)
  # Same losses/metrics and parameters as one device with the same global batch.
  for a, b in zip(m1, m2):
    for k in a:
      np.testing.assert_allclose(a[k][0], b[k][0], rtol=2e-5, atol=1e-6, err_msg=k)
  jax.tree.map(
    lambda x, y: np.testing.assert_allclose(x[0], y[0], rtol=2e-5, atol=1e-6), s1, s2
  )
  changed = jax.tree.map(
    lambda x, y: float(np.abs(np.asarray(x, np.float64) - y[0]).max()), learner.policy_params,
    s1.policy_params,
  )
  assert max(jax.tree.leaves(changed)) > 1e-5  # the step did something

  # The full trainer runs sharded and rejects a batch it cannot split.
  env = toy_env.ToyPrimitiveEnv()
  small = cfg.replace(
    replay_capacity=256, rollout_steps_per_env=4, updates_per_epoch=2, num_chunks=1,
    prefill_env_steps=0,
  )
  _, params, metrics = train.train(env, small, num_envs=4, num_epochs=1)
  assert metrics["training/nonfinite"] == 0.0 and metrics["training/replay_size"] > 0
  for bad in (dict(num_envs=3), dict(num_envs=4, config=small.replace(batch_size=7))):
    kwargs = dict(config=small, num_epochs=1)
    kwargs.update(bad)
    try:
      train.train(env, **kwargs)
    except ValueError as e:
      assert "divisible by the device count 2" in str(e), e
    else:
      raise AssertionError(f"no ValueError for {bad}")
  print("MULTIDEVICE_OK")
  """
)


def test_two_devices_match_one_device():
  env = dict(os.environ)
  env["XLA_FLAGS"] = (
    env.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=2"
  ).strip()
  env["JAX_PLATFORMS"] = "cpu"
  proc = subprocess.run(
    [sys.executable, "-c", SCRIPT], env=env, capture_output=True, text=True, timeout=300
  )
  assert proc.returncode == 0 and "MULTIDEVICE_OK" in proc.stdout, proc.stdout + proc.stderr

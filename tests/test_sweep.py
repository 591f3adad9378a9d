"""beta/gamma sweep: every grid point trained at once (replicas) equals separate single runs,
and the sweep writes its table, JSON and heatmaps.

The toy env's `info["beta"]`/`info["gamma"]` change its reward (band width, miss penalty), so
a replica that lost its gains (e.g. at an auto-reset) would learn something else.
"""

import argparse
import dataclasses
import json
import os

import jax
import numpy as np
import pytest
import toy_task

from envs_mjx import toy as toy_env
from envs_mjx import wrappers
from impjax import sweep
from impjax.agents import acting, train

ENV = toy_env.ToyPrimitiveEnv()
CFG = toy_task.TINY_SAC
N, EPOCHS, SEED = 8, 2, 1
BETAS, GAMMAS = [0.0, 1.0], [0.5]
CONTROL_STEPS = ENV.horizon + max(ENV.durations)


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
  result = sweep.run_sweep(
    ENV,
    CFG,
    betas=BETAS,
    gammas=GAMMAS,
    num_envs=N,
    num_epochs=EPOCHS,
    seed=SEED,
    eval_envs=16,
    eval_every=EPOCHS,
    num_control_steps=CONTROL_STEPS,
  )
  result["run"] = {"task": "toy", "method": "imp-hrl", "seed": SEED}
  out = str(tmp_path_factory.mktemp("sweep"))
  return result, out, sweep.write_outputs(result, out)


def _flat(params):
  return np.concatenate([np.ravel(x) for x in jax.tree.leaves(jax.device_get(params))])


def test_grid_points_equal_single_runs(swept):
  result, _, _ = swept
  for g, (beta, gamma) in enumerate(sweep.grid_points(BETAS, GAMMAS)):
    env = dataclasses.replace(ENV, beta=beta, gamma=gamma)
    _, params, metrics = train.train(env, CFG, num_envs=N, seed=SEED, num_epochs=EPOCHS)
    point = jax.tree.map(lambda x, g=g: x[g], result["params"])
    np.testing.assert_allclose(_flat(point), _flat(params), rtol=1e-5, atol=1e-6)
    for key in ("critic_loss", "actor_loss"):
      np.testing.assert_allclose(result["points"][g][key], metrics[f"training/{key}"], rtol=1e-5)
  # The gains matter: the two points did not learn the same thing.
  a, b = (jax.tree.map(lambda x, g=g: x[g], result["params"]) for g in (0, 1))
  assert not np.allclose(_flat(a), _flat(b))


def test_sweep_writes_table_json_heatmaps(swept):
  result, out, paths = swept
  for p in paths.values():
    assert os.path.getsize(p) > 0
  with open(paths["heatmap_success"], "rb") as f:
    assert f.read(8) == b"\x89PNG\r\n\x1a\n"
  with open(paths["json"]) as f:
    saved = json.load(f)
  assert saved["betas"] == BETAS and saved["gammas"] == GAMMAS
  assert [(p["beta"], p["gamma"]) for p in saved["points"]] == sweep.grid_points(BETAS, GAMMAS)
  for p in saved["points"]:
    assert set(p) >= {"success", "max_force_mean", "max_force_std", "episode_return"}
    assert 0.0 <= p["success"] <= 1.0
  assert saved["curves"]["env_steps"] == [result["env_steps"]]
  np.testing.assert_allclose(
    saved["curves"]["success"][-1], [p["success"] for p in saved["points"]]
  )
  table = open(paths["markdown"]).read()
  assert "## Success rate (%)" in table and "## Max interaction force" in table
  assert "| γ \\ β | 0 | 1 |" in table
  assert os.path.isdir(os.path.join(out, "params", str(EPOCHS)))


def test_auto_reset_keeps_persistent_info():
  env = toy_env.ToyPrimitiveEnv(horizon=2)
  r = acting.init_rollout(env, jax.random.split(jax.random.PRNGKey(0), 3))
  r = r.replace(env_state=wrappers.set_info(r.env_state, {"beta": 2.0, "gamma": 0.25}))

  def policy(params, obs, key):
    return jax.numpy.tile(jax.numpy.array([0.0, 0.0, 1.0, 0.5, 0.0]), (obs.shape[0], 1))

  episodes = 0.0
  for t in range(6):  # primitive 2 takes 3 steps > horizon 2: every call ends an episode
    r, _, _, stats = acting.control_step(env, policy, None, r, jax.random.PRNGKey(t))
    episodes += float(stats["episodes"])
  assert episodes == 6
  np.testing.assert_array_equal(np.asarray(r.env_state.info["beta"]), 2.0)
  np.testing.assert_array_equal(np.asarray(r.env_state.info["gamma"]), 0.25)


def test_replica_info_validation():
  with pytest.raises(ValueError, match="not in the env's info"):
    train.train(ENV, CFG, num_envs=N, num_epochs=0, replica_info={"betta": [1.0, 2.0]})
  with pytest.raises(ValueError, match="replica count"):
    train.train(
      ENV, CFG, num_envs=N, num_epochs=0, replica_info={"beta": [1.0]}, replica_seeds=[0, 1]
    )


def _args(**kw):
  p = argparse.ArgumentParser()
  sweep.add_arguments(p)
  args = p.parse_args([])
  for k, v in kw.items():
    setattr(args, k, v)
  return args


def test_cli_rejects_bad_grids_and_non_adaptive_methods(capsys):
  assert sweep.run(_args(beta="1,x")) == 2
  assert sweep.run(_args(gamma="1,1")) == 2
  assert sweep.run(_args(method="maple")) == 2
  assert "no adaptive controller" in capsys.readouterr().err
  assert sweep.run(_args(task="no-such-task")) == 2
  assert "not registered" in capsys.readouterr().err

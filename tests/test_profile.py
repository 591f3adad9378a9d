"""The training-loop profile (impjax.agents.profile) on the toy env: the breakdown adds up, the
trace folder gets files, and profiling changes nothing about the run (no timing asserted)."""

import os

import jax
import numpy as np
import pytest

from envs_mjx import toy as toy_env
from impjax.agents import config, profile, train

ENV = toy_env.ToyPrimitiveEnv()
CFG = config.get_config(
  "fast",
  batch_size=32,
  replay_capacity=2048,
  prefill_env_steps=128,
  updates_per_epoch=8,
  rollout_steps_per_env=8,
  policy_hidden_layer_sizes=(16,),
  q_hidden_layer_sizes=(16,),
)


@pytest.fixture(scope="module")
def profiled(tmp_path_factory):
  out = str(tmp_path_factory.mktemp("profile"))
  eval_fn = train.make_eval_fn(ENV, CFG, num_envs=4, num_control_steps=ENV.horizon + 3)
  result = train.profile_training(
    ENV, CFG, num_envs=8, profile_dir=out, num_epochs=6, eval_fn=eval_fn, eval_every=2
  )
  return out, result


def test_breakdown_parts_are_positive_and_fit_in_the_epoch(profiled):
  _, p = profiled
  for key in ("rollout_s", "update_s", "sample_s", "epoch_s", "epoch_wall_s", "first_epoch_s"):
    assert p[key] > 0, key
  assert p["host_s"] >= 0 and p["eval_s"] >= 0 and p["checkpoint_s"] >= 0
  assert p["epoch_wall_s"] == pytest.approx(p["epoch_s"] + p["host_s"])
  # The chunks alone against the fused epoch: same work, so within a generous factor (the CPU
  # is shared with other jobs; a copy per timed call, dispatch of each chunk).
  assert p["rollout_s"] + p["update_s"] <= 10 * p["epoch_s"] + 0.05
  assert p["sample_s"] <= p["update_s"] * 10 + 0.05
  assert p["recompiles"] == 0  # the epoch program is compiled once
  assert p["loop_compiles"] >= 1  # the evaluator's first compile, in the epoch of the first eval
  assert p["env_steps_per_epoch"] == 8 * 8 and p["updates_per_epoch"] == 8
  assert len(p["epochs"]) == 6 and p["epochs_measured"] >= 1
  assert "epoch (8 envs" in profile.format_breakdown(p)


def test_trace_folder_gets_files(profiled):
  out, p = profiled
  assert os.path.exists(os.path.join(out, "profile.json"))
  assert p["trace_dir"] == os.path.join(out, "trace")
  files = [f for _, _, fs in os.walk(p["trace_dir"]) for f in fs]
  assert any(f.endswith(".xplane.pb") for f in files), files
  assert sum(e["traced"] for e in p["epochs"]) == 2 and not p["epochs"][0]["traced"]


def test_profiling_does_not_change_the_run(profiled, tmp_path):
  kw = dict(num_envs=8, seed=3, num_epochs=3)
  _, plain, m0 = train.train(ENV, CFG, **kw)
  _, profiled_params, m1 = train.train(ENV, CFG, profile_dir=str(tmp_path), **kw)
  for a, b in zip(jax.tree.leaves(plain), jax.tree.leaves(profiled_params), strict=True):
    np.testing.assert_array_equal(a, b)
  assert m0["training/critic_loss"] == m1["training/critic_loss"]

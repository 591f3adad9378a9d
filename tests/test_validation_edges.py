"""Values at the edges of their ranges still train: one tiny Lift run on CPU (one compile,
a few minutes cold). Kept apart from test_validation.py, which runs in seconds."""

from __future__ import annotations

import json

import envs_mjx
from impjax import cli


def test_a_run_with_every_option_at_an_edge_of_its_range(tmp_path, capsys):
  out = tmp_path / "run"
  argv = ["train", "--out", str(out), "--no-progress", "--num-envs", "1", "--eval-envs", "1"]
  argv += ["--eval-every", "1", "--env-steps", "1", "--seed", "0", "--beta", "0", "--gamma", "0"]
  argv += ["--stop-at-success", "0", "--stop-patience", "1", "--time-limit", "0"]  # 0: one epoch
  argv += ["--stop-confirm-evals", "1"]  # 1, not its edge 0: a confirmation eval runs in a real run
  for kv in (
    "horizon=1", "coupling_weight=1", "init_qpos_noise=0", "table_friction=[0.8,0.8]",
    "aff_penalty=0",
  ):  # fmt: skip
    argv += ["--env", kv]
  for kv in (
    "discount=1", "tau=1", "prefill_env_steps=0", "num_chunks=1", "rollout_steps_per_env=1",
    "updates_per_epoch=1", "batch_size=1", "replay_capacity=1", "entropy_schedule_env_steps=0",
    "policy_hidden_layer_sizes=[8]", "q_hidden_layer_sizes=[8]",
  ):  # fmt: skip
    argv += ["--sac", kv]
  assert cli.main(argv) == 0, capsys.readouterr().err
  config = json.loads((out / "config.json").read_text())
  assert config["sac"]["discount"] == 1 and config["env_overrides"]["beta"] == 0
  # The default primitive frame is recorded, so a later default cannot change the run.
  assert config["env_overrides"]["primitive_frame"] == "table"
  low, high = envs_mjx.default_config(config["task"]).primitives.grasp_push_xyz_bounds
  assert config["env_overrides"]["grasp_push_xyz_bounds"] == [list(low), list(high)]
  # The coupling too: the override given, and the default of the term it did not set.
  assert config["env_overrides"]["coupling_weight"] == 1
  default = envs_mjx.default_config(config["task"]).couple_unscored
  assert config["env_overrides"]["couple_unscored"] is default
  assert (out / "checkpoints" / "1").is_dir()

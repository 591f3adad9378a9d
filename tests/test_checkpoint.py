"""Run-folder checkpoints: round trip, zero-size leaves (MJX data has some), pruning."""

import numpy as np
import pytest

import envs_mjx
from impjax import checkpoint


def test_round_trip_with_empty_leaves_and_pruning(tmp_path):
  tree = {
    "empty": np.zeros((0,), np.float32),
    "empty2d": np.zeros((4, 0), np.int32),
    "x": np.arange(6, dtype=np.float32).reshape(2, 3),
    "n": np.int32(7),
  }
  for step in (1, 2, 3):
    checkpoint.save_tree(str(tmp_path), "checkpoints", step, {**tree, "n": np.int32(step)})
  assert checkpoint.latest_step(str(tmp_path)) == 3
  assert sorted(int(p.name) for p in (tmp_path / "checkpoints").iterdir()) == [2, 3]
  restored = checkpoint.restore_tree(str(tmp_path), "checkpoints", 3, tree)
  assert restored["empty"].shape == (0,) and restored["empty2d"].shape == (4, 0)
  np.testing.assert_array_equal(restored["x"], tree["x"])
  assert int(restored["n"]) == 3


def test_policy_only_params_restore_without_critics(tmp_path):
  """A record saved by save_policy_params (no critics) restores into the full AgentParams
  structure with q and target_q None and the policy and temperatures as saved; a full
  params/ checkpoint restores as before."""
  from impjax.agents.train import AgentParams

  rng = np.random.default_rng(0)
  full = AgentParams(
    policy={"w": rng.normal(size=(3, 4)).astype(np.float32)},
    q={"w": rng.normal(size=(4, 2)).astype(np.float32)},
    target_q={"w": rng.normal(size=(4, 2)).astype(np.float32)},
    log_alpha={"s": np.float32(-1.5), "p": np.float32(0.25)},
  )
  checkpoint.save_tree(str(tmp_path / "full"), "params", 5, full)
  checkpoint.save_policy_params(str(tmp_path / "slim"), 5, full.policy, full.log_alpha)
  optional = ("q", "target_q")
  got = checkpoint.restore_tree(str(tmp_path / "full"), "params", 5, full, optional)
  np.testing.assert_array_equal(got.q["w"], full.q["w"])
  slim = checkpoint.restore_tree(str(tmp_path / "slim"), "params", 5, full, optional)
  assert slim.q is None and slim.target_q is None
  np.testing.assert_array_equal(slim.policy["w"], full.policy["w"])
  assert float(slim.log_alpha["p"]) == 0.25 and float(slim.log_alpha["s"]) == -1.5
  # Smaller on disk than the full one; without `optional` a slim record is an error, not None.
  size = lambda d: sum(f.stat().st_size for f in (tmp_path / d).rglob("*") if f.is_file())  # noqa: E731
  assert size("slim") < size("full")

  with pytest.raises(checkpoint.CheckpointReadError):
    checkpoint.restore_tree(str(tmp_path / "slim"), "params", 5, full)


def test_missing_run_folder_is_explained(tmp_path):

  with pytest.raises(FileNotFoundError, match="not a run folder"):
    checkpoint.read_config(str(tmp_path / "nope"))


def test_a_recorded_run_keeps_its_sac_settings_when_the_preset_changes(monkeypatch):
  """--resume (and eval) rebuild a run's SAC config from config.json's recorded `sac`, not from
  today's preset: a preset whose defaults changed since (e.g. LayerNorm critics) must not
  change the networks or the temperature cap under a run half way through."""
  import dataclasses

  from impjax.agents import config as sac_config
  from impjax.train_run import build_configs

  run_cfg = dict(
    task="door", method="imp-hrl", preset="cpu", num_envs=32, env_steps=100_000,
    env_overrides={}, sac_overrides={},
  )  # fmt: skip
  _, before = build_configs(run_cfg)
  recorded = {**run_cfg, "sac": dataclasses.asdict(before)}
  new_cpu = sac_config.cpu().replace(
    q_layer_norm=not before.q_layer_norm, max_alpha=3.0, batch_size=512
  )
  monkeypatch.setitem(sac_config.PRESETS, "cpu", lambda: new_cpu)
  assert build_configs(run_cfg)[1] == new_cpu  # a new run takes today's preset
  _, resumed = build_configs(recorded)
  assert resumed == before and resumed.q_layer_norm == before.q_layer_norm != new_cpu.q_layer_norm
  assert checkpoint.recorded_sac_config(recorded) == before
  # A field this version no longer has: a clear error, not a TypeError deep inside.
  with pytest.raises(ValueError, match="not SACConfig fields"):
    checkpoint.recorded_sac_config({**recorded, "sac": {**recorded["sac"], "old_knob": 1}})


def test_a_run_recorded_before_the_primitive_frame_evaluates_in_the_world_frame():
  """Runs record their primitive frame; config.json files without it were trained when the
  primitives' frame was the world's, so they resume and evaluate in that frame."""
  old = {"task": "lift", "env_overrides": {}}
  assert checkpoint.recorded_env_overrides(old)["primitive_frame"] == "world"
  assert checkpoint.recorded_env_overrides({"task": "door"})["primitive_frame"] == "world"
  assert checkpoint.recorded_env_overrides({"task": "toy", "env_overrides": {}}) == {}  # no table
  recorded = {"task": "door", "env_overrides": {"primitive_frame": "table", "beta": 2.0}}
  assert checkpoint.recorded_env_overrides(recorded)["primitive_frame"] == "table"
  assert checkpoint.recorded_env_overrides(recorded)["beta"] == 2.0


def test_a_run_recorded_before_its_coupling_resumes_with_the_coupling_it_trained_with():
  """Runs record their stiffness coupling; config.json files without it trained with the
  compliance bonus at w = 0.1 on the scored primitives alone (sessions 14-16), whatever
  today's defaults are."""
  old = checkpoint.recorded_env_overrides({"task": "lift", "env_overrides": {}})
  assert old["coupling_weight"] == 0.1 and old["couple_unscored"] is False
  cfg = envs_mjx.default_config("lift", **old)
  assert (cfg.coupling_weight, cfg.couple_unscored) == (0.1, False)
  new = {"coupling_weight": 0.3, "couple_unscored": True}
  assert (
    checkpoint.recorded_env_overrides({"task": "door", "env_overrides": new}).items() >= new.items()
  )
  assert "coupling_weight" not in checkpoint.recorded_env_overrides({"task": "toy"})


def test_a_run_recorded_before_the_tax_default_keeps_the_coupling_it_trained_with():
  """The tax is the default since session 33; a record without `coupling_tax` trained with the
  bonus, and one that asked for the tax without its own weight (sessions 23-30) paid it at its
  coupling_weight: each evaluates with what it trained with."""
  bonus = checkpoint.recorded_env_overrides(
    {"task": "door", "env_overrides": {"coupling_weight": 0.3, "couple_unscored": True}}
  )
  cfg = envs_mjx.default_config("door", **bonus)
  assert envs_mjx.default_config("door").coupling_tax and not cfg.coupling_tax
  old_tax = {"coupling_weight": 0.3, "couple_unscored": True, "coupling_tax": True}
  recorded = checkpoint.recorded_env_overrides({"task": "wipe", "env_overrides": old_tax})
  cfg = envs_mjx.default_config("wipe", **recorded)
  # None: the tax's weight is coupling_weight (base.primitive_affordance), 0.3 here, not 0.1.
  assert cfg.coupling_tax and cfg.coupling_tax_weight is None and cfg.coupling_weight == 0.3
  assert envs_mjx.default_config("wipe").coupling_tax_weight == 0.1


def test_a_lift_run_recorded_before_its_grasp_range_evaluates_with_maples():
  """Lift runs record their grasp range; config.json files without it trained with MAPLE's
  0.80-0.85 m, so they resume and evaluate with it (the other tasks' ranges never changed)."""
  old = {"task": "lift", "env_overrides": {"primitive_frame": "table"}}
  maple = [[-0.30, -0.30, 0.80], [0.15, 0.30, 0.85]]
  assert checkpoint.recorded_env_overrides(old)["grasp_push_xyz_bounds"] == maple
  cfg = envs_mjx.default_config("lift", **checkpoint.recorded_env_overrides(old))
  assert cfg.primitives.grasp_push_xyz_bounds == ((-0.30, -0.30, 0.80), (0.15, 0.30, 0.85))
  assert "grasp_push_xyz_bounds" not in checkpoint.recorded_env_overrides({"task": "door"})
  bounds = [[0, 0, 0.82], [0, 0, 0.83]]
  new = {"task": "lift", "env_overrides": {"grasp_push_xyz_bounds": bounds}}
  assert checkpoint.recorded_env_overrides(new)["grasp_push_xyz_bounds"] == bounds


@pytest.mark.parametrize("task", ["lift", "door", "wipe", "cleanup"])
def test_every_recorded_env_setting_has_a_default_and_a_legacy_value(task):
  """A new run records each of `RECORDED_ENV_KEYS` at today's default; a record without them
  gets each one's legacy value, except the grasp range outside Lift (never changed there)."""
  from impjax import train_run

  cfg = envs_mjx.default_config(task)
  recorded = train_run.with_recorded_defaults({}, cfg)
  assert tuple(recorded) == checkpoint.RECORDED_ENV_KEYS
  assert recorded["grasp_push_xyz_bounds"] == [
    list(b) for b in cfg.primitives.grasp_push_xyz_bounds
  ]
  assert recorded["coupling_weight"] == cfg.coupling_weight
  legacy = checkpoint.recorded_env_overrides({"task": task, "env_overrides": {}})
  expected = set(checkpoint.RECORDED_ENV_KEYS) - (
    {"grasp_push_xyz_bounds"} if task != "lift" else set()
  )
  assert set(legacy) == expected
  # What a record holds wins over the legacy value.
  assert checkpoint.recorded_env_overrides({"task": task, "env_overrides": recorded}) == recorded


def test_snapshots_are_kept_first_past_each_multiple_across_a_resume(tmp_path):
  """`--keep-params-every-steps 25000` with params saved every 20 epochs of 512 env steps after
  a 4,096-step prefill: the saves at 34,816, 55,296 and 75,776 env steps are the first past 25k,
  50k, 75k, each recorded with its env steps (not epoch x 512), and a resumed run (new hooks,
  same folder) goes on from the kept ones, not from zero."""
  from impjax.train_run import _RunHooks

  assert not checkpoint.snapshot_due(None, 20_480, 25_000)
  assert checkpoint.snapshot_due(None, 25_000, 25_000)
  assert not checkpoint.snapshot_due(30_720, 40_960, 25_000)
  assert checkpoint.snapshot_due(30_720, 51_200, 25_000)
  assert checkpoint.snapshot_due(30_720, 200_000, 25_000)  # several multiples in one save

  out = str(tmp_path)
  tree = {"w": np.ones((2,), np.float32)}
  hooks = _RunHooks(out, 200_000, False, None, keep_params_every_steps=25_000)
  steps = lambda epoch: 4096 + 512 * epoch  # noqa: E731  (a prefill, then 512 an epoch)
  for epoch in range(20, 120, 20):
    hooks.params_fn(epoch, steps(epoch), {"w": tree["w"] * epoch})
  hooks = _RunHooks(out, 200_000, False, None, keep_params_every_steps=25_000)
  for epoch in range(120, 220, 20):
    hooks.params_fn(epoch, steps(epoch), {"w": tree["w"] * epoch})
  # Saves at 14,336, 24,576, 34,816 (first past 25k), ..., 55,296 (50k), 75,776 (75k), 106,496.
  assert checkpoint.kept_epochs(out) == [60, 100, 140, 180, 200]  # with params/' last two
  assert checkpoint.snapshot_env_steps(out) == {60: 34816, 100: 55296, 140: 75776, 200: 106496}
  assert sorted(int(p.name) for p in (tmp_path / "params").iterdir()) == [180, 200]
  got = checkpoint.restore_tree(out, checkpoint.SNAPSHOTS, 100, tree)
  np.testing.assert_array_equal(got["w"], [100.0, 100.0])
  assert checkpoint.epoch_kind(out, 60) == checkpoint.SNAPSHOTS
  assert checkpoint.epoch_kind(out, 180) == "params"
  with pytest.raises(FileNotFoundError, match=r"epoch 70 \(params/ and snapshots/ hold: 60, 100"):
    checkpoint.epoch_kind(out, 70)
  # Without the option nothing goes to snapshots/.
  plain = _RunHooks(str(tmp_path / "plain"), 200_000, False, None)
  plain.params_fn(100, 51_200, tree)
  assert not (tmp_path / "plain" / checkpoint.SNAPSHOTS).exists()

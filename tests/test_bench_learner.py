"""``impjax bench --learner`` on the toy env at tiny sizes: its rows, JSON and tables (no timing
asserted)."""

import json

from impjax import bench, bench_cli, bench_learner


def test_learner_rows_json_and_table(tmp_path, capsys):
  path = tmp_path / "learner.json"
  argv = ["--learner", "--task", "toy", "--batch-sizes", "16,32", "--widths", "8"]
  argv += ["--num-envs", "4", "--sgd-steps", "3", "--repeats", "1", "--budget-s", "1"]
  argv += ["--train-epochs", "2", "--json", str(path)]
  argv += ["--sac", "replay_capacity=256", "--sac", "updates_per_epoch=4", "--sac", "num_chunks=2"]
  argv += ["--sac", "batch_size=32"]  # the training rows' batch (the preset's is 8192)
  assert bench_cli.main(argv) == 0
  out = json.loads(path.read_text())
  assert out["complete"] is True and "device" in out
  learner = [r for r in out["rows"] if r["backend"] == "learner"]
  train = [r for r in out["rows"] if r["backend"] == "train"]
  assert sorted((r["width"], r["batch_size"]) for r in learner) == [(8, 16), (8, 32)]
  for r in learner + train:
    for key in ("task", "backend", "num_envs", "physics_steps_per_s", "control_steps_per_s",
                "primitive_calls_per_s"):  # fmt: skip
      assert key in r  # the SPEC's keys, null where they do not apply
    assert r["physics_steps_per_s"] is None and r["preset"] == "massive"
  for r in learner:
    assert r["num_envs"] is None and r["q_layer_norm"] is True
    assert r["sgd_steps_per_s"] > 0
    assert (
      abs(r["samples_per_s"] - r["sgd_steps_per_s"] * r["batch_size"]) < 1e-6 * r["samples_per_s"]
    )
  (t,) = train
  assert t["num_envs"] == 4 and t["env_steps_per_s"] > 0 and t["updates_per_epoch"] == 4
  assert t["env_steps_per_epoch"] == 16 * 4 and t["batch_size"] == 32
  assert path.with_suffix(".png").exists()
  printed = capsys.readouterr().out
  assert "SGD step alone (massive preset" in printed and "end-to-end training" in printed


def test_learner_flags_parse_with_defaults():
  import argparse

  p = argparse.ArgumentParser()
  bench_cli.add_arguments(p)
  args = p.parse_args(["--learner"])
  assert args.learner and args.preset == "massive" and args.batch_sizes is None
  assert bench._size_list(bench_learner.DEFAULT_BATCH_SIZES, [], "x")[-1] == 32768
  assert not p.parse_args([]).learner  # the physics bench is unchanged without the flag

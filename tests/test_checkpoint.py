"""Run-folder checkpoints: round trip, zero-size leaves (MJX data has some), pruning."""

import numpy as np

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


def test_missing_run_folder_is_explained(tmp_path):
  import pytest

  with pytest.raises(FileNotFoundError, match="not a run folder"):
    checkpoint.read_config(str(tmp_path / "nope"))

"""Faults lose nothing: atomic checkpoints, damaged ones skipped, a full disk stops the run with
its earlier checkpoints intact, and a run killed at a random moment resumes with at most one
eval interval lost. Training runs use the toy env dressed as a task (tests/toy_task.py)."""

from __future__ import annotations

import errno
import os
import random
import subprocess
import sys
import time

import numpy as np
import pytest
import toy_task

from impjax import checkpoint

TREE = {"x": np.arange(6, dtype=np.float32).reshape(2, 3), "n": np.int32(0)}


def _save(run, step):
  return checkpoint.save_tree(str(run), "checkpoints", step, {**TREE, "n": np.int32(step)})


def _data_file(path):
  """The largest file of a saved checkpoint (an array's data)."""
  files = [os.path.join(r, n) for r, _, ns in os.walk(path) for n in ns]
  files = [f for f in files if os.path.basename(f) != checkpoint.MANIFEST]
  return max(files, key=os.path.getsize)


def test_save_is_atomic_and_resaving_a_step_replaces_it(tmp_path):
  _save(tmp_path, 1)
  _save(tmp_path, 2)
  _save(tmp_path, 2)  # a resumed run reaching the same epoch again
  names = sorted(os.listdir(tmp_path / "checkpoints"))
  assert names == ["1", "2"]  # no partial or old folders left
  step, tree = checkpoint.restore_latest(str(tmp_path), "checkpoints", TREE)
  assert step == 2 and int(tree["n"]) == 2


def test_a_save_killed_midway_leaves_nothing_that_counts(tmp_path):
  _save(tmp_path, 1)
  # What a kill -9 during a save leaves: an unfinished hidden folder (and orbax's tmp one).
  (tmp_path / "checkpoints" / ".partial-2-12345").mkdir()
  (tmp_path / "checkpoints" / ".partial-2-12345" / "junk").write_bytes(b"x")
  (tmp_path / "checkpoints" / "2.orbax-checkpoint-tmp-99").mkdir()
  assert checkpoint.latest_step(str(tmp_path)) == 1
  _save(tmp_path, 2)
  assert sorted(os.listdir(tmp_path / "checkpoints")) == ["1", "2"]


@pytest.mark.parametrize("damage", ["truncate", "corrupt", "delete"])
def test_damaged_latest_checkpoint_falls_back_to_the_previous(tmp_path, damage):
  _save(tmp_path, 1)
  path = _save(tmp_path, 2)
  data = _data_file(path)
  if damage == "truncate":
    with open(data, "r+b") as f:
      f.truncate(os.path.getsize(data) // 2)
  elif damage == "corrupt":  # same size, one byte changed
    raw = bytearray(open(data, "rb").read())
    raw[len(raw) // 2] ^= 0xFF
    open(data, "wb").write(bytes(raw))
  else:
    os.remove(data)
  skipped = []
  step, tree = checkpoint.restore_latest(
    str(tmp_path), "checkpoints", TREE, on_skip=lambda s, e: skipped.append((s, str(e)))
  )
  assert step == 1 and int(tree["n"]) == 1
  word = {"truncate": "truncated", "corrupt": "corrupted", "delete": "missing"}[damage]
  assert skipped[0][0] == 2 and word in skipped[0][1]


def test_no_readable_checkpoint_is_one_clear_error(tmp_path):
  path = _save(tmp_path, 1)
  with open(_data_file(path), "r+b") as f:
    f.truncate(1)
  with pytest.raises(checkpoint.CheckpointReadError, match="no readable checkpoints/ checkpoint"):
    checkpoint.restore_latest(str(tmp_path), "checkpoints", TREE)


def _full_disk(monkeypatch, after: int = 0):
  """The writer fails with ENOSPC from its ``after``-th call on, having written a partial file."""
  real = checkpoint._write
  calls = {"n": 0}

  def write(path, tree):
    calls["n"] += 1
    if calls["n"] <= after:
      return real(path, tree)
    os.makedirs(path, exist_ok=True)
    with open(os.path.join(path, "half_written"), "wb") as f:
      f.write(b"\0" * 100)
    raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

  monkeypatch.setattr(checkpoint, "_write", write)
  return real


def test_full_disk_while_saving_keeps_the_earlier_checkpoints(tmp_path, monkeypatch):
  _save(tmp_path, 1)
  _full_disk(monkeypatch)
  with pytest.raises(checkpoint.CheckpointWriteError, match="No space left on device") as e:
    _save(tmp_path, 2)
  assert e.value.errno == errno.ENOSPC
  assert sorted(os.listdir(tmp_path / "checkpoints")) == ["1"]  # the partial one removed
  step, _ = checkpoint.restore_latest(str(tmp_path), "checkpoints", TREE)
  assert step == 1


@pytest.fixture
def toy_make(monkeypatch):
  import envs_mjx

  monkeypatch.setattr(envs_mjx, "make", lambda *a, **k: toy_task.ToyTask())


def test_full_disk_during_training_stops_with_a_clear_message(
  tmp_path, toy_make, monkeypatch, capsys
):
  from impjax import cli

  # Each epoch saves params/ and checkpoints/ (and best/ on a new best): let 2 epochs' worth
  # through, fail from then on.
  real = _full_disk(monkeypatch, after=4)
  rc = cli.main(toy_task.train_argv(str(tmp_path / "run"), 6))
  err = capsys.readouterr().err
  assert rc == 1
  assert "No space left on device" in err and "are intact" in err and "--resume" in err
  assert "Traceback" not in err
  kept = checkpoint.latest_step(str(tmp_path / "run"))
  assert kept is not None and kept >= 1
  assert not [n for n in os.listdir(tmp_path / "run" / "checkpoints") if not n.isdigit()]
  # Space again: the run continues from what was kept.
  monkeypatch.setattr(checkpoint, "_write", real)
  rc = cli.main(toy_task.train_argv(str(tmp_path / "run"), 6) + ["--resume"])
  assert rc == 0
  assert checkpoint.latest_step(str(tmp_path / "run")) == 6


def _epochs(out):
  from impjax.run_logging import read_metrics

  return [r["training/epoch"] for r in read_metrics(out)]


def test_damaged_latest_checkpoint_resumes_from_the_previous(tmp_path, toy_make, capsys):
  from impjax import cli

  out = str(tmp_path / "run")
  assert cli.main(toy_task.train_argv(out, 3)) == 0
  latest = checkpoint.latest_step(out)
  assert latest == 3
  with open(_data_file(os.path.join(out, "checkpoints", "3")), "r+b") as f:
    f.truncate(10)
  capsys.readouterr()
  assert cli.main(toy_task.train_argv(out, 4) + ["--resume"]) == 0
  err = capsys.readouterr().err
  assert "skipping damaged checkpoint 3" in err and "truncated" in err
  assert _epochs(out) == [1, 2, 3, 4]  # epoch 3 re-run once, not logged twice


def test_kill_9_at_a_random_moment_loses_at_most_one_eval_interval(tmp_path):
  out = str(tmp_path / "run")
  script = os.path.join(os.path.dirname(__file__), "toy_task.py")
  argv = [sys.executable, script, *toy_task.train_argv(out, 100_000)]
  proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
  try:
    deadline = time.time() + 240
    while checkpoint.latest_step(out) is None:
      assert proc.poll() is None, proc.stderr.read().decode()
      assert time.time() < deadline, "no checkpoint within 240 s"
      time.sleep(0.05)
    time.sleep(random.uniform(0.0, 2.0))  # mid-epoch, mid-eval or mid-checkpoint
  finally:
    proc.kill()
    proc.wait()
  done = max(_epochs(out))
  kept = checkpoint.latest_step(out)
  assert done - kept <= 1  # eval_every=1: at most one interval of work lost
  # --time-limit 0: one more epoch after the restore is enough to see it continue.
  res = subprocess.run(
    [*argv, "--resume", "--time-limit", "0"], capture_output=True, text=True, timeout=300
  )
  assert res.returncode == 0, res.stderr
  epochs = _epochs(out)
  assert epochs == list(range(1, len(epochs) + 1))  # contiguous, nothing twice
  assert epochs[-1] >= kept + 1

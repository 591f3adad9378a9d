"""The ``impjax`` command line: help for every verb, clear errors for bad input."""

import subprocess
import sys

import pytest

from impjax.cli import VERBS


def _impjax(*args, timeout=120):
  return subprocess.run(
    [sys.executable, "-m", "impjax.cli", *args], capture_output=True, text=True, timeout=timeout
  )


def test_top_level_help_lists_every_verb():
  out = _impjax("--help")
  assert out.returncode == 0
  for verb in VERBS:
    assert verb in out.stdout


@pytest.mark.parametrize("verb", sorted(VERBS))
def test_every_verb_has_help(verb):
  out = _impjax(verb, "--help")
  assert out.returncode == 0, out.stderr
  assert "usage: impjax" in out.stdout and "not available" not in out.stderr


def test_train_rejects_unknown_method_with_the_valid_ones(tmp_path):
  out = _impjax("train", "--method", "mapel", "--out", str(tmp_path / "run"))
  assert out.returncode == 2
  assert "unknown method 'mapel'" in out.stderr and "imp-hrl" in out.stderr


def test_eval_of_a_missing_run_folder_is_an_error(tmp_path):
  out = _impjax("eval", str(tmp_path / "nothing"))
  assert out.returncode == 2 and "no run folder" in out.stderr

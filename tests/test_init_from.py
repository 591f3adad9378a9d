"""`impjax train --init-from RUN`: a new run that starts from another run's policy, critics and
temperatures (the toy env dressed as a task, tests/toy_task.py)."""

from __future__ import annotations

import json
import os

import jax
import numpy as np
import pytest
import toy_task

from impjax import checkpoint, run_logging

# Learning rates and tau so small that float32 parameters cannot move: a run trained with them
# ends with the parameters it started from, so its saved params show where it started.
FROZEN = [
  "--sac", "policy_learning_rate=1e-30", "--sac", "q_learning_rate=1e-30",
  "--sac", "alpha_learning_rate=1e-30", "--sac", "tau=1e-30",
]  # fmt: skip


@pytest.fixture(scope="module")
def toy_cli(tmp_path_factory):
  """`cli.main` with `envs_mjx.make` returning the toy task, and a source run of 2 epochs."""
  import envs_mjx
  from impjax import cli

  with pytest.MonkeyPatch.context() as mp:
    mp.setattr(envs_mjx, "make", lambda *a, **k: toy_task.ToyTask())
    src = str(tmp_path_factory.mktemp("init") / "src")
    assert cli.main(toy_task.train_argv(src, 2)) == 0
    yield cli.main, src


def _flat(run_dir):
  params = checkpoint.load_params(run_dir).params
  return np.concatenate([np.ravel(x) for x in jax.tree.leaves(jax.device_get(params))])


def test_a_warm_started_run_begins_from_the_source_runs_parameters(toy_cli, tmp_path, capsys):
  main, src = toy_cli
  warm, cold = str(tmp_path / "warm"), str(tmp_path / "cold")
  assert main(toy_task.train_argv(warm, 1) + FROZEN + ["--init-from", src]) == 0
  assert main(toy_task.train_argv(cold, 1) + FROZEN) == 0
  np.testing.assert_allclose(_flat(warm), _flat(src), rtol=1e-6, atol=1e-12)
  # Without --init-from the same frozen run keeps its own fresh initialisation.
  assert np.max(np.abs(_flat(cold) - _flat(src))) > 1e-3
  record = checkpoint.read_config(warm)["init_from"]
  src_rows = [r for r in run_logging.read_metrics(src) if r["training/epoch"] == 2]
  assert record == {
    "run": os.path.abspath(src),
    "epoch": 2,
    "env_steps": src_rows[-1]["env_steps"],
  }
  assert record["env_steps"] == toy_task.PREFILL + 2 * toy_task.EPOCH_STEPS
  # `impjax eval` says where the run started (its epochs count from there).
  assert main(["eval", warm, "--episodes", "4", "--out", str(tmp_path / "eval.json")]) == 0
  assert json.loads((tmp_path / "eval.json").read_text())["init_from"] == record
  assert f"warm-started from   {os.path.abspath(src)} (epoch 2, " in capsys.readouterr().out


def test_a_warm_start_from_an_earlier_kept_epoch(toy_cli, tmp_path, capsys):
  main, src = toy_cli
  out = str(tmp_path / "run")
  assert main(toy_task.train_argv(out, 1) + ["--init-from", src, "--init-epoch", "1"]) == 0
  assert checkpoint.read_config(out)["init_from"]["epoch"] == 1
  assert "entropy schedule starts again" in capsys.readouterr().out


@pytest.mark.parametrize(
  "extra, message",
  [
    (["--init-epoch", "7"], "has no parameters of epoch 7 (params/ and snapshots/ hold: 1, 2)"),
    (["--method", "maple"], "is a run of --method imp-hrl, this run's --method is maple"),
    (["--sac", "q_hidden_layer_sizes=[32,32,32]"], "its networks"),
    (["--sac", "policy_hidden_layer_sizes=[16,16]"], "its networks differ from this run's at"),
    (["--resume"], "give one of them"),
  ],
)
def test_a_warm_start_that_cannot_work_is_refused_before_a_folder_is_written(
  toy_cli, tmp_path, capsys, extra, message
):
  main, src = toy_cli
  out = str(tmp_path / "run")
  assert main(toy_task.train_argv(out, 1) + ["--init-from", src, *extra]) == 2
  err = capsys.readouterr().err
  assert message in err and "Traceback" not in err
  assert not os.path.exists(os.path.join(out, "config.json"))


def test_init_epoch_needs_init_from_and_a_missing_source_is_named(toy_cli, tmp_path, capsys):
  main, _ = toy_cli
  out = str(tmp_path / "run")
  assert main(toy_task.train_argv(out, 1) + ["--init-epoch", "1"]) == 2
  assert "give --init-from" in capsys.readouterr().err
  assert main(toy_task.train_argv(out, 1) + ["--init-from", str(tmp_path / "none")]) == 2
  assert f"no run folder {tmp_path / 'none'}" in capsys.readouterr().err


def test_policy_delay_holds_policy_and_temperatures_while_the_critics_learn():
  """`policy_delay_env_steps`: until then only the critics move (a warm start's policy is not
  pulled around by critics fitted to a handful of fresh transitions); 0 moves everything."""
  from envs_mjx import toy as toy_env
  from impjax.agents import train

  env = toy_env.ToyPrimitiveEnv()
  _, start, _ = train.train(env, toy_task.TINY_SAC, num_envs=16, seed=1, num_epochs=1)

  def after(delay):
    cfg = toy_task.TINY_SAC.replace(policy_delay_env_steps=delay)
    return train.train(env, cfg, num_envs=16, seed=2, num_epochs=2, restore_params=start)[1]

  def moved(a, b):
    return max(float(np.max(np.abs(np.asarray(x) - np.asarray(y))))
               for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True))  # fmt: skip

  held, free = after(10**9), after(0)
  assert moved(held.policy, start.policy) == 0.0 and moved(held.log_alpha, start.log_alpha) == 0.0
  assert moved(held.q, start.q) > 1e-4
  assert moved(free.policy, start.policy) > 1e-4 and moved(free.log_alpha, start.log_alpha) > 0

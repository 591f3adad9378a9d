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


def test_resume_can_extend_but_not_shorten_a_run(tmp_path):
  from impjax import checkpoint

  run = tmp_path / "run"
  checkpoint.write_config(str(run), {"task": "lift", "env_steps": 1000})
  out = _impjax("train", "--out", str(run), "--resume", "--env-steps", "500")
  assert out.returncode == 2 and "can only be extended" in out.stderr
  # Extending: checked before anything is written, so a resume that cannot go ahead (no
  # checkpoint here) leaves config.json as it was.
  out = _impjax("train", "--out", str(run), "--resume", "--env-steps", "2000", timeout=600)
  assert out.returncode == 2 and "no checkpoint to resume from" in out.stderr
  assert checkpoint.read_config(str(run))["env_steps"] == 1000


def test_resume_refuses_run_settings_that_differ_from_the_run_and_names_them(tmp_path):
  """`impjax train --resume --sac tau=0.001` would train on with the run's own tau: refused,
  naming each differing flag and the run's value; flags that agree with the run (`--task
  lift` naming its folder) pass. Checked in-process, before JAX starts."""
  import argparse

  from impjax import checkpoint, train_cli

  run = tmp_path / "run"
  saved = {"task": "lift", "method": "imp-hrl", "num_envs": 32, "seed": 1,
           "env_overrides": {"horizon": 100}, "sac_overrides": {"tau": 0.005}}  # fmt: skip
  checkpoint.write_config(str(run), saved)
  p = argparse.ArgumentParser()
  train_cli.add_arguments(p)

  def conflicts(*argv):
    return train_cli.resume_conflicts(p.parse_args(["--resume", *argv]), saved)

  assert (
    conflicts("--task", "lift", "--seed", "1", "--env", "horizon=100", "--sac", "tau=0.005") == []
  )
  assert conflicts("--num-envs", "64", "--sac", "tau=0.001", "--env", "k_max=900") == [
    "--num-envs 64 (the run's: 32)",
    "--env k_max=900 (the run's: its default)",
    "--sac tau=0.001 (the run's: 0.005)",
  ]
  assert conflicts("--beta", "2.0") == ["--env beta=2.0 (the run's: its default)"]
  out = _impjax("train", "--out", str(run), "--resume", "--task", "wipe")
  assert out.returncode == 2
  assert "trained with other settings: --task wipe (the run's: lift)" in out.stderr
  assert "another --out" in out.stderr


def test_walltime_continues_across_resume(tmp_path):
  import json

  from impjax import run_logging

  rows = [
    {"env_steps": 10, "training/epoch": 1, "training/walltime": 5.0},
    {"env_steps": 20, "training/epoch": 2, "training/walltime": 9.0},
    # Resumed once from epoch 2: the process clock restarted, the total went on.
    {"env_steps": 30, "training/epoch": 3, "training/walltime": 2.0,
     "training/walltime_total": 11.0},
  ]  # fmt: skip
  (tmp_path / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
  logged = run_logging.logged_rows(str(tmp_path))
  assert run_logging.walltime_at(logged, 2) == 9.0
  assert run_logging.walltime_at(logged, 3) == 11.0
  assert run_logging.walltime_at(logged, 7) == 11.0  # epoch not logged: the last record
  assert run_logging.walltime_at(run_logging.logged_rows(str(tmp_path / "none")), 1) == 0.0


def test_eval_compresses_repeated_primitives():
  from impjax.eval_cli import format_sequence

  seq = ["grasp", "reach"] + ["atomic"] * 3 + ["reach", "atomic"]
  assert format_sequence(seq) == "grasp -> reach -> atomic x3 -> reach -> atomic"
  assert format_sequence([]) == ""


def test_best_eval_tracking(tmp_path):
  import json
  import math

  from impjax import run_logging

  best = run_logging.BestEval()
  seen = []
  for success in (0.0, 0.5, 0.4, 0.5, float("nan"), 0.9, 0.1):
    best.update(success)
    seen.append(best.take_improvement())
  # A new best only on strict improvement (the first crossing is kept), never on NaN.
  assert seen == [True, True, False, False, False, True, False] and best.best == 0.9
  assert not best.take_improvement()
  # On --resume the best so far comes from the log.
  rows = [{"env_steps": 1}] + [
    {"env_steps": i + 2, "eval/episode_success": v} for i, v in enumerate([0.3, 0.7, 0.2])
  ]
  (tmp_path / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
  assert run_logging.best_success(run_logging.logged_rows(str(tmp_path))) == 0.7
  assert run_logging.best_success(run_logging.logged_rows(str(tmp_path / "none"))) == -math.inf


def test_stage_fractions_of_all_and_of_the_failed_episodes():
  import math

  import numpy as np

  from impjax.eval_cli import stage_fractions

  success = np.array([True, False, False, True])
  stages = {"grasped": np.array([True, True, False, True]), "lifted": np.array([1, 0, 0, 1], bool)}
  reached, failed = stage_fractions(stages, success)
  assert reached == {"grasped": 0.75, "lifted": 0.5}
  assert failed == {"grasped": 0.5, "lifted": 0.0}  # of episodes 1 and 2
  _, none_failed = stage_fractions(stages, np.ones(4, bool))
  assert all(math.isnan(v) for v in none_failed.values())
  assert stage_fractions({}, success) == ({}, {})


def test_eval_best_without_best_params_is_an_error(tmp_path):
  import dataclasses

  from impjax import checkpoint
  from impjax.agents import config

  sac = dataclasses.asdict(config.fast())
  checkpoint.write_config(
    str(tmp_path), {"task": "lift", "method": "imp-hrl", "env_overrides": {}, "sac": sac}
  )
  out = _impjax("eval", str(tmp_path), "--best", timeout=600)
  assert out.returncode == 2 and "best/ is empty" in out.stderr


def test_eval_of_an_epoch_not_kept_lists_the_kept_ones(tmp_path):
  import dataclasses

  import numpy as np

  from impjax import checkpoint
  from impjax.agents import config

  sac = dataclasses.asdict(config.fast())
  checkpoint.write_config(
    str(tmp_path), {"task": "lift", "method": "imp-hrl", "env_overrides": {}, "sac": sac}
  )
  checkpoint.save_tree(str(tmp_path), "params", 40, {"w": np.zeros(2, np.float32)})
  checkpoint.save_tree(str(tmp_path), checkpoint.SNAPSHOTS, 20, {"w": np.zeros(2, np.float32)})
  out = _impjax("eval", str(tmp_path), "--epoch", "30", timeout=600)
  assert out.returncode == 2, out.stderr
  assert "no parameters of epoch 30 (params/ and snapshots/ hold: 20, 40)" in out.stderr
  # A folder of snapshots alone (params/ empty) is a run to evaluate by epoch.
  (tmp_path / "params" / "40").rename(tmp_path / "elsewhere")
  out = _impjax("eval", str(tmp_path), "--epoch", "30", timeout=600)
  assert out.returncode == 2 and "(params/ and snapshots/ hold: 20)" in out.stderr, out.stderr


def test_resume_moves_records_after_the_checkpoint_aside(tmp_path):
  import json

  from impjax import run_logging

  rows = [{"env_steps": 10 * e, "training/epoch": e} for e in range(1, 6)]
  (tmp_path / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
  # Checkpoint at epoch 3, the interrupted process logged up to 5: epochs 4-5 will be re-run.
  kept = run_logging.supersede_rows(str(tmp_path), 3)
  assert kept == rows[:3] == run_logging.logged_rows(str(tmp_path))
  aside = [json.loads(x) for x in (tmp_path / "metrics.superseded.jsonl").read_text().split("\n")
           if x]  # fmt: skip
  assert aside == rows[3:]
  assert run_logging.supersede_rows(str(tmp_path), 3) == rows[:3]  # nothing more to move
  assert len((tmp_path / "metrics.superseded.jsonl").read_text().splitlines()) == 2


def test_train_confirms_a_stop_on_fresh_evals_by_default_and_says_so(capsys):
  """The default stop needs 3 fresh evals to agree with the curve eval that reached the target
  (the suite's rule), and the last line gives their success beside the selected curve eval's."""
  import argparse

  from impjax import train_cli, train_run

  p = argparse.ArgumentParser()
  train_cli.add_stop_arguments(p)
  assert p.parse_args([]).stop_confirm_evals == 3
  assert p.parse_args(["--stop-confirm-evals", "0"]).stop_confirm_evals == 0
  stopped = {"training/env_steps": 34816, "training/stopped_early": 1.0}
  stopped |= {"eval/episode_success": 1.0, "eval/confirm_success": 0.9583, "eval/confirm_rounds": 3}
  train_run._report_done(stopped, 200_000, "runs/x", 0.0, 0.9, None)
  out = capsys.readouterr().out
  assert "stopped early: eval success reached 0.9" in out
  assert "final eval success 1.00 (3 fresh evals of the same params: 0.96)" in out
  train_run._report_done({"eval/episode_success": 0.5}, 200_000, "runs/x", 0.0, 0.9, None)
  out = capsys.readouterr().out
  assert "final eval success 0.50; run folder runs/x" in out and "fresh" not in out


def test_eval_line_gives_success_confirmation_and_stages_of_a_curve_eval():
  from impjax import train_run

  assert train_run.eval_line(512, {"training/sps": 80.0}) is None  # an epoch without an eval
  wipe = {"eval/episode_success": 0.0, "eval/stage/table_contact": 1.0}  # sorted by name, as
  wipe |= {"eval/stage/wiped_90pct": 0.4, "eval/stage/wiped_half": 0.85}  # a run logs them
  assert train_run.eval_line(300_000, wipe) == (
    "eval at 300000 env steps: success 0.00; stages table_contact 100 %, wiped_half 85 %, "
    "wiped_90pct 40 %"
  )
  door = {"eval/episode_success": 1.0, "eval/confirm_success": 0.98, "eval/confirm_rounds": 3}
  assert train_run.eval_line(34816, door) == (
    "eval at 34816 env steps: success 1.00 (3 fresh evals: 0.98)"
  )


def test_a_new_runs_default_budget_leaves_room_past_where_its_task_learnt():
  """Without --env-steps a run gets its task's budget: twice the env steps to 90 % of every
  committed CPU-suite record of the task at least (learning-suite-tf, -tax and -one-cpu:
  Door 25-55k, Lift 66-178k), and for Wipe the
  env steps at which the default IMP-HRL seed 0 stopped (a 200k budget ended every Wipe run
  before it learnt). A given --env-steps wins."""
  import glob
  import json
  import os

  from impjax import train_cli

  root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
  records = [
    path
    for name in ("learning-suite-tf", "learning-suite-tax", "learning-suite-one-cpu")
    for path in glob.glob(os.path.join(root, "docs", "data", name, "*", "eval.json"))
  ]
  if not records:
    pytest.skip("the learning-suite records are not in this checkout")
  for path in records:
    with open(path) as f:
      rec = json.load(f)
    assert train_cli.env_steps_budget(rec["task"], None) >= 2 * rec["env_steps_to_90"], path
  wipe = os.path.join(root, "docs", "data", "cpu-2026-12-20", "wipe-long", "wipe-imp-hrl-s0")
  with open(os.path.join(wipe, "metrics.jsonl")) as f:
    stopped_at = max(json.loads(line)["env_steps"] for line in f)
  assert train_cli.env_steps_budget("wipe", None) >= stopped_at == 833_536
  assert train_cli.env_steps_budget("wipe", 5_000) == 5_000
  assert train_cli.env_steps_budget("toy", None) == train_cli.DEFAULT_ENV_STEPS

"""The learning regression suite's bookkeeping: its runs, resume/skip, export and table.

The training itself is `impjax train`'s (tested in test_resume, test_cli); here it is replaced
by a stand-in that writes what a finished run folder holds.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os

import numpy as np
import orbax.checkpoint as ocp
import pytest

import envs_mjx
from envs_mjx import base
from impjax import checkpoint, suite, train_run

AGENT_FIELDS = ("policy", "q", "target_q", "log_alpha")


def test_cpu_suite_is_lift_and_door_both_methods_three_seeds():
  names = {r.name for r in suite.SUITES["cpu"]}
  methods = ("imp-hrl", "maple")
  want = {f"{t}-{m}-s{s}" for t in ("lift", "door") for m in methods for s in (0, 1, 2)}
  assert names == want
  assert all(r.env_steps <= 1_000_000 for r in suite.SUITES["cpu"])
  assert {r.task for r in suite.SUITES["gpu"]} == {"lift", "door", "wipe", "cleanup"}


def test_time_to_target_reads_the_first_curve_eval_at_90():
  rows = [
    {"training/env_steps": 10, "training/walltime_total": 1.0},
    {"training/env_steps": 20, "training/walltime_total": 2.0, "eval/episode_success": 0.5},
    {"training/env_steps": 30, "training/walltime_total": 3.0, "eval/episode_success": 0.9},
    {"training/env_steps": 40, "training/walltime_total": 4.0, "eval/episode_success": 1.0},
  ]
  assert suite.time_to_target(rows) == (30.0, 3.0)
  assert suite.time_to_target(rows[:2]) == (None, None)


def _fake_train(calls, runs=None):
  """A stand-in for `suite.train_and_evaluate`: records each run's name in `calls` (and the
  SuiteRun itself in `runs`), writes a finished run's files and returns its eval.json."""

  def train_and_evaluate(run, run_dir, progress=True):
    calls.append(run.name)
    if runs is not None:
      runs.append(run)
    params = {k: {"w": np.full((2, 2), i, np.float32)} for i, k in enumerate(AGENT_FIELDS)}
    checkpoint.save_tree(run_dir, "params", 7, params)
    os.makedirs(os.path.join(run_dir, "checkpoints", "7"), exist_ok=True)
    open(os.path.join(run_dir, "config.json"), "w").write("{}\n")
    rows = [{"training/env_steps": 10_000 * i, "eval/episode_success": 0.3 * i} for i in (1, 3)]
    with open(os.path.join(run_dir, "metrics.jsonl"), "w") as f:
      f.writelines(json.dumps(r) + "\n" for r in rows)
    result = dict(
      task=run.task, method=run.method, seed=run.seed, success_rate=0.97,
      max_force_mean=120.0, max_force_std=10.0, compositionality=0.9,
      env_steps_to_90=50_000, seconds_to_90=600.0, env_steps_trained=60_000,
    )  # fmt: skip
    json.dump(result, open(os.path.join(run_dir, "eval.json"), "w"))
    return result

  return train_and_evaluate


def test_run_suite_skips_finished_runs_and_exports(tmp_path, monkeypatch, capsys):
  calls = []
  monkeypatch.setattr(suite, "train_and_evaluate", _fake_train(calls))
  out, export = str(tmp_path / "runs"), str(tmp_path / "data")
  assert suite.run_suite("cpu", out, export, only="door-imp-hrl", progress=False) == 0
  assert calls == ["door-imp-hrl-s0", "door-imp-hrl-s1", "door-imp-hrl-s2"]
  # A second call trains nothing: every run has its eval.json.
  assert suite.run_suite("cpu", out, export, only="door-imp-hrl", progress=False) == 0
  assert len(calls) == 3
  exported = tmp_path / "data" / "door-imp-hrl-s1"
  assert sorted(os.listdir(exported)) == ["config.json", "eval.json", "metrics.jsonl", "params"]
  assert os.listdir(exported / "params") == ["7"]  # the final params, no checkpoints
  # ... holding the policy and temperatures as trained, without the critics.
  saved = ocp.StandardCheckpointer().restore(str(exported / "params" / "7"))
  assert sorted(saved) == ["log_alpha", "policy"]
  np.testing.assert_array_equal(saved["log_alpha"]["w"], np.full((2, 2), 3, np.float32))
  table = (tmp_path / "data" / "summary.md").read_text()
  assert "| door-imp-hrl-s2 | 50,000 | 600 s | 60,000 | 97 % | 120 ± 10 | 0.90 | n/a |" in table
  # A record without a stop rule stopped on its curve eval alone (every one before session 13).
  assert table.count("| n/a | curve 95 % |") == 3
  # The critics and cap each record was trained with (the `cpu` preset changed between them).
  sac = {"q_layer_norm": False, "max_alpha": 2.0}
  with open(tmp_path / "data" / "door-imp-hrl-s1" / "config.json", "w") as f:
    json.dump({"sac": sac}, f)
  assert suite.run_labels(str(tmp_path / "data" / "door-imp-hrl-s1"))["sac_label"] == "plain, cap 2"
  assert "| 0.90 | plain, cap 2 |" in suite.write_summary("cpu", str(tmp_path / "data"))
  # Its primitive frame: none recorded, so the world frame of the runs before the option.
  assert suite.frame_label({"sac": sac}) == "n/a"  # no task
  with open(tmp_path / "data" / "door-imp-hrl-s1" / "config.json", "w") as f:
    json.dump({"task": "door", "sac": sac}, f)
  assert suite.run_labels(str(tmp_path / "data" / "door-imp-hrl-s1"))["frame_label"] == "world"
  with open(tmp_path / "data" / "door-imp-hrl-s1" / "config.json", "w") as f:
    json.dump({"task": "door", "sac": sac, "env_overrides": {"primitive_frame": "table"}}, f)
  assert "| curve 95 % | table | default |" in suite.write_summary("cpu", str(tmp_path / "data"))
  # The grasp range: Lift records before it was recorded trained with MAPLE's.
  assert suite.grasp_label({"task": "lift"}) == "0.8-0.85"
  bounds = [[-0.3, -0.3, 0.815], [0.15, 0.3, 0.84]]
  assert suite.grasp_label(
    {"task": "lift", "env_overrides": {"grasp_push_xyz_bounds": bounds}}
  ) == ("0.815-0.84")
  # The stiffness coupling: records before it was recorded trained with w = 0.1 alone.
  assert suite.coupling_label({"task": "lift", "method": "imp-hrl"}) == "w 0.1"
  variant = {"coupling_weight": 0.3, "couple_unscored": True}
  assert (
    suite.coupling_label({"task": "door", "method": "imp-hrl", "env_overrides": variant})
    == "w 0.3, unscored too"
  )
  assert (
    suite.coupling_label(
      {
        "task": "lift",
        "method": "imp-hrl",
        "env_overrides": {**variant, "coupling_box_scale": 0.5, "coupling_box_decay": 100.0},
      }
    )
    == "w 0.3, unscored too, bonus box x0.5 decay 100"
  )
  for key, words in (
    ("coupling_tax", "tax on placed"),
    ("coupling_unscored_bonus", "unscored bonus"),
  ):
    cfg = {"task": "door", "method": "imp-hrl", "env_overrides": {**variant, key: True}}
    assert suite.coupling_label(cfg) == f"w 0.3, unscored too, {words}"
  small = {**variant, "coupling_tax": True, "coupling_tax_weight": 0.1}
  assert (
    suite.coupling_label({"task": "door", "method": "imp-hrl", "env_overrides": small})
    == "w 0.3, unscored too, tax on placed w 0.1"
  )
  assert (
    suite.coupling_label({"task": "door", "method": "maple", "env_overrides": variant}) == "none"
  )
  # Another part of the suite exported later: the table keeps the earlier rows.
  capsys.readouterr()
  assert suite.run_suite("cpu", out, export, only="lift-maple-s0", progress=False) == 0
  # The table it prints labels the run folder's critics too ("{}": none recorded).
  assert "| 0.90 | n/a |" in capsys.readouterr().out
  with open(os.path.join(out, "lift-maple-s0", "config.json"), "w") as f:
    json.dump({"sac": {"q_layer_norm": True, "max_alpha": None}}, f)
  assert suite.run_suite("cpu", out, None, only="lift-maple-s0", progress=False) == 0
  assert "| 0.90 | LayerNorm, no cap |" in capsys.readouterr().out
  table = (tmp_path / "data" / "summary.md").read_text()
  assert table.count("| door-imp-hrl-s") == 3 and "| lift-maple-s0 |" in table
  # The curves of every exported run, one panel per task.
  png = (tmp_path / "data" / "curves.png").read_bytes()
  assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 5_000
  # An `impjax eval` of a run still in training writes a plain eval.json: not finished.
  plain = tmp_path / "runs" / "lift-maple-s1"
  plain.mkdir()
  (plain / "eval.json").write_text(json.dumps({"success_rate": 0.7}))
  assert suite.finished_result(str(plain)) is None and suite.finished(
    str(tmp_path / "runs" / "door-imp-hrl-s0")
  )
  rule = {"success": 0.95, "patience": 2, "confirm_evals": 3}
  assert suite.stop_label({"stop_rule": rule}) == "curve 95 % x2 in a row + 3 x 32 fresh"
  with pytest.raises(ValueError, match="valid suites"):
    suite.run_suite("tpu")


class _FakeWorker:
  """Stands in for a worker process: finishes (writes the run folder) after `polls` polls."""

  def __init__(self, argv, log, fake, polls, code, live):
    self.argv, self.log, self.polls, self.code, self.live = argv, log, polls, code, live
    self.fake = fake
    live.append(self)

  def poll(self):
    self.polls -= 1
    if self.polls > 0:
      return None
    self.live.remove(self)
    if self.code == 0:
      name = self.argv[self.argv.index("--suite-only") + 1]
      run = next(r for r in suite.SUITES["cpu"] if r.name == name)
      out = self.argv[self.argv.index("--out") + 1]
      self.fake(run, os.path.join(out, name))
    return self.code


def test_jobs_run_at_most_n_workers_and_report_failures(tmp_path, monkeypatch, capsys):
  """`--jobs 2`: never more than two workers alive, each the suite run alone in its own
  `impjax reproduce --suite cpu --suite-only RUN` process; a failed worker is reported and
  the others' results are still tabled."""
  calls, live, peak, argvs = [], [], [0], []
  fake = _fake_train(calls)

  def launch(argv, log, env):
    argvs.append(argv)
    code = 3 if "door-maple-s1" in argv else 0
    worker = _FakeWorker(argv, log, fake, polls=2, code=code, live=live)
    peak[0] = max(peak[0], len(live))
    return worker

  monkeypatch.setattr(suite, "_launch", launch)
  out = str(tmp_path / "runs")
  # The first run is finished already: no worker for it.
  fake(suite.SUITES["cpu"][0], os.path.join(out, suite.SUITES["cpu"][0].name))
  code = suite.run_jobs("cpu", suite.SUITES["cpu"][:6], out, jobs=2, progress=False,
                        launch=launch, poll_s=0.0)  # fmt: skip
  assert code == ["door-maple-s1"]
  assert peak[0] == 2 and not live
  assert len(argvs) == 5
  assert argvs[0][1:] == ["-m", "impjax.cli", "reproduce", "--suite", "cpu", "--suite-only",
                          "door-imp-hrl-s1", "--out", out, "--no-progress"]  # fmt: skip
  # Through run_suite: the failed run is named, the exit code says so, the others are tabled.
  monkeypatch.setattr(suite, "train_and_evaluate", _fake_train([]))
  assert (
    suite.run_suite("cpu", str(tmp_path / "r2"), only="door", progress=False, jobs=2, poll_s=0.0)
    == 1
  )
  printed = capsys.readouterr().out
  assert "failed: door-maple-s1" in printed
  assert printed.count("| door-") == 5
  with pytest.raises(ValueError, match="--jobs must be a positive integer"):
    suite.run_suite("cpu", str(tmp_path / "r3"), jobs=0)


def test_suite_variant_records_its_env_overrides_and_refuses_another(tmp_path, monkeypatch):
  """`reproduce --suite cpu --env couple_unscored=true`: every run and worker gets the
  override, a folder started with other overrides is not resumed into it, and bad keys fail
  before any training."""
  seen = []
  monkeypatch.setattr(suite, "train_and_evaluate", _fake_train([], seen))
  assert suite.run_suite("cpu", str(tmp_path), only="door-imp-hrl-s0", progress=False,
                         env_overrides={"couple_unscored": True}) == 0  # fmt: skip
  assert seen and seen[0].env_overrides == {"couple_unscored": True}
  assert suite.run_config(seen[0])["env_overrides"] == {"couple_unscored": True}
  argv = suite.job_command("cpu", seen[0], "out", progress=False)
  assert argv[argv.index("--env") : argv.index("--env") + 2] == ["--env", "couple_unscored=true"]
  with pytest.raises(ValueError, match="unknown env option 'couple_unscord'"):
    suite.run_suite("cpu", str(tmp_path), env_overrides={"couple_unscord": True})
  # Resume check: the recorded settings (frame, grasp range, coupling) are part of a variant.
  door = envs_mjx.default_config("door")
  today = train_run.with_recorded_defaults({}, door)
  assert not suite.variant_differences({"task": "door", "env_overrides": today}, {})
  variant = {**today, "couple_unscored": not door.couple_unscored}
  assert not suite.variant_differences(
    {"task": "door", "env_overrides": variant}, {"couple_unscored": not door.couple_unscored}
  )
  assert suite.variant_differences({"task": "door", "env_overrides": variant}, {})
  assert suite.variant_differences(
    {"task": "door", "env_overrides": today}, {"couple_unscored": not door.couple_unscored}
  )
  # A record from before a setting was recorded has its legacy value: the world frame is not
  # today's table frame; Door's grasp range, never recorded then and never changed, is not compared.
  legacy = {k: v for k, v in today.items() if k != "primitive_frame"}
  assert suite.variant_differences({"task": "door", "env_overrides": legacy}, {})
  no_range = {k: v for k, v in today.items() if k != "grasp_push_xyz_bounds"}
  assert not suite.variant_differences({"task": "door", "env_overrides": no_range}, {})
  # Lists in config.json and tuples in the request are the same values.
  bounds = today["grasp_push_xyz_bounds"]
  assert not suite.variant_differences(
    {"task": "door", "env_overrides": today}, {"grasp_push_xyz_bounds": tuple(map(tuple, bounds))}
  )


def test_pooled_forces_are_the_moments_of_all_successful_episodes():
  # Two seeds: 2 successes at 10 and 30 N (mean 20, std 10), 1 success at 50 N (std 0).
  rows = [
    dict(task="door", method="maple", success_rate=0.5, episodes=4, max_force_mean=20.0,
         max_force_std=10.0),
    dict(task="door", method="maple", success_rate=0.25, episodes=4, max_force_mean=50.0,
         max_force_std=0.0),
    dict(task="door", method="imp-hrl", success_rate=0.0, episodes=4, max_force_mean=math.nan,
         max_force_std=math.nan),
  ]  # fmt: skip
  pooled = suite.pooled_forces(rows)
  forces = np.array([10.0, 30.0, 50.0])
  assert set(pooled) == {("door", "maple")}  # no successes: no force
  p = pooled[("door", "maple")]
  assert (p["episodes"], p["runs"]) == (3, 2)
  assert p["mean"] == pytest.approx(forces.mean()) and p["std"] == pytest.approx(forces.std())
  assert "| door | maple | 2 | 3 | 30 ± 16 |" in suite.pooled_force_table(rows)


def test_a_suite_folder_begun_under_the_earlier_coupling_is_refused_with_what_differs(tmp_path):
  """A run folder whose config.json records no coupling (the runs before it was recorded,
  w = 0.1 on placed primitives) is not resumed as a run of today's default suite: the error
  names the settings that differ and says what to do."""
  run = suite.SUITES["cpu"][0]  # door-imp-hrl-s0
  run_dir = tmp_path / run.name
  (run_dir / "checkpoints" / "20").mkdir(parents=True)  # a checkpoint: the suite would resume
  cfg = suite.run_config(run)
  cfg["env_overrides"] = {"primitive_frame": "table"}  # recorded before the coupling was
  with open(run_dir / "config.json", "w") as f:
    json.dump(cfg, f)
  today = envs_mjx.default_config("door")
  differences = suite.variant_differences(cfg, {})
  assert differences["coupling_weight"] == (0.1, today.coupling_weight)
  assert differences["couple_unscored"] == (False, today.couple_unscored)
  assert differences["coupling_tax"] == (False, True)  # the bonus, before the tax was the default
  with pytest.raises(ValueError, match=r"coupling_weight 0\.1 \(this suite: 0\.3\).*own --out"):
    suite.train_and_evaluate(run, str(run_dir), progress=False)
  # The same folder is the variant of the earlier coupling, and no longer differs from it.
  # (The tax's weight is not compared with the tax off on both sides: it is unused there.)
  earlier = {"coupling_weight": 0.1, "couple_unscored": False, "coupling_tax": False}
  assert suite.variant_differences(cfg, earlier) == {}
  assert suite.variant_differences(cfg, {**earlier, "coupling_tax": True}) != {}
  # MAPLE's records are today's whatever coupling they recorded: it scores MAPLE's affordance.
  maple = {**cfg, "method": "maple"}
  assert set(suite.variant_differences(maple, {})) == set()
  # ... but still on the settings outside the coupling.
  assert set(suite.variant_differences(maple, {"primitive_frame": "world"})) == {"primitive_frame"}


def test_coupling_keys_are_the_task_configs_coupling_fields():
  """The settings a method without coupling skips are the coupling's fields, all of them (a new
  coupling field must join the list, or MAPLE records would be refused on it)."""
  fields = {f.name for f in dataclasses.fields(envs_mjx.default_config("door"))}
  assert set(base.COUPLING_KEYS) <= fields
  assert {f for f in fields if "coupl" in f} == set(base.COUPLING_KEYS)


def test_suite_sac_variant_reaches_every_run_and_worker_and_is_not_resumed_as_another(
  tmp_path, monkeypatch
):
  """`reproduce --suite cpu --sac policy_learning_rate=1e-4`: the override joins each run's own
  SAC settings (the GPU suite keeps its GPU_SAC), reaches the `--jobs` worker's command line,
  fails on a bad key before any training, and a folder begun with other SAC settings is refused
  with what differs."""
  seen = []
  monkeypatch.setattr(suite, "train_and_evaluate", _fake_train([], seen))
  lr = {"policy_learning_rate": 1e-4}
  assert suite.run_suite("cpu", str(tmp_path), only="door-imp-hrl-s0", progress=False,
                         sac_overrides=lr) == 0  # fmt: skip
  assert seen[-1].sac_overrides == lr
  assert suite.run_config(seen[-1])["sac_overrides"] == lr
  argv = suite.job_command("cpu", seen[-1], "out", progress=False)
  assert argv[argv.index("--sac") : argv.index("--sac") + 2] == [
    "--sac",
    "policy_learning_rate=0.0001",
  ]
  assert suite.run_suite("gpu", str(tmp_path / "g"), only="door-imp-hrl-s0", progress=False,
                         sac_overrides=lr) == 0  # fmt: skip
  assert seen[-1].sac_overrides == {**suite.GPU_SAC, **lr}
  with pytest.raises(ValueError, match="unknown SAC option 'policy_learning_rat'"):
    suite.run_suite("cpu", str(tmp_path), sac_overrides={"policy_learning_rat": 1e-4})
  with pytest.raises(ValueError, match="policy_learning_rate must be a positive finite number"):
    suite.run_suite("cpu", str(tmp_path), sac_overrides={"policy_learning_rate": -1.0})
  # A folder with a checkpoint, begun with today's SAC settings, is not resumed as the variant.
  run = suite.SUITES["cpu"][0]
  run_dir = tmp_path / "resume" / run.name
  (run_dir / "checkpoints" / "20").mkdir(parents=True)
  with open(run_dir / "config.json", "w") as f:
    json.dump(suite.run_config(run), f)
  variant = dataclasses.replace(run, sac_overrides=lr)
  monkeypatch.undo()
  with pytest.raises(
    ValueError, match=r"sac_overrides \{\} \(this suite: .*policy_learning_rate.*own --out"
  ):
    suite.train_and_evaluate(variant, str(run_dir), progress=False)

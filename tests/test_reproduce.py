"""Reproduction driver on a tiny toy run: the report's tables and figures have the paper's
structure, and every derived number equals `impjax.metrics` on the stored data."""

import argparse
import copy
import json
import os

import numpy as np
import pytest
import toy_task

from envs_mjx import toy as toy_env
from impjax import metrics, reproduce

ENV = toy_env.ToyPrimitiveEnv()
CFG = toy_task.TINY_SAC
SEEDS = [0, 1]
# The toy run's fixed settings; each test adds its seeds, epochs and episode counts.
TOY = dict(
  task="toy",
  method="imp-hrl",
  num_envs=8,
  success_episodes=8,
  curve_episodes=8,
  num_control_steps=ENV.horizon + max(ENV.durations),
)
PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def report(tmp_path_factory):
  out = str(tmp_path_factory.mktemp("reproduce"))
  ours = reproduce.run_experiment(
    ENV,
    CFG,
    **TOY,
    seeds=SEEDS,
    num_epochs=4,
    eval_every=1,
    force_episodes=16,
    comp_runs=5,
    params_dir=os.path.join(out, "params", "toy-imp-hrl"),
  )
  # A second method from the same data, made different, to fill a second table row.
  other = copy.deepcopy(ours)
  other["method"] = "maple"
  other["success"]["per_seed"] = [0.25, 0.75]
  other["force"]["max_contact_force"] = [[float(i) for i in range(16)]] * 2
  other["force"]["success"] = [[i % 2 == 0 for i in range(16)]] * 2
  other["sequences"] = [[[0, 1, 2], [0, 2], [2]], [[1, 1], [1, 2]]]
  other["curve"]["episode_return"] = [[0.0, 1.0, 2.0, 2.0], [0.0, 0.5, 2.0, 2.0]]
  results = [ours, other]
  for r in results:
    reproduce.save_result(out, r)
  paths = reproduce.write_report(reproduce.load_results(out), out, skipped=["wipe"])
  return results, out, paths


def _load(paths, name):
  with open(paths[name]) as f:
    return json.load(f)


def test_run_experiment_records_every_seed(report):
  (ours, _), _, _ = report
  curve = ours["curve"]
  assert len(curve["env_steps"]) == 4 and np.all(np.diff(curve["env_steps"]) > 0)
  for key in ("walltime", "episode_return", "episode_success"):
    assert np.shape(curve[key]) == (len(SEEDS), 4)
  assert np.shape(ours["force"]["max_contact_force"]) == (len(SEEDS), 16)
  assert len(ours["success"]["per_seed"]) == len(SEEDS) and len(ours["sequences"]) == len(SEEDS)
  assert all(len(s) <= 5 for s in ours["sequences"])
  assert len(ours["samples"]) == 5
  profile = ours["stiffness_profile"]
  assert len(profile["primitive"]) == len(profile["stiffness"]) >= ENV.horizon
  assert set(profile["primitive"]) <= set(ours["primitive_names"])


def test_final_params_saved_per_seed(report):
  _, out, _ = report
  import jax
  import orbax.checkpoint as ocp

  saved = ocp.StandardCheckpointer().restore(os.path.join(out, "params", "toy-imp-hrl", "0"))
  leaves = jax.tree.leaves(saved)
  assert leaves and all(np.shape(x)[0] == len(SEEDS) for x in leaves)
  # The seeds are independent runs (trained together), not copies of one.
  assert any(not np.allclose(x[0], x[1]) for x in leaves)


def test_report_files_have_the_papers_structure(report):
  _, out, paths = report
  expected = {
    "success_table.md",
    "success_table.json",
    "max_force.png",
    "max_force.json",
    "compositionality.png",
    "compositionality.json",
    "learning_curves.png",
    "learning_curves.json",
    "success_curves.png",
    "stiffness_profiles.png",
  }
  assert expected <= set(paths)
  for name in expected:
    assert os.path.getsize(paths[name]) > 0
    if name.endswith(".png"):
      with open(paths[name], "rb") as f:
        assert f.read(8) == PNG
  lines = open(paths["success_table.md"]).read().splitlines()
  header = next(i for i, line in enumerate(lines) if line.startswith("| |"))
  assert lines[header] == "| | Toy | Wipe |"  # a column per task, skipped ones included
  assert lines[header + 2].startswith("| MAPLE (Simulation) | 50.0 ± 25.0 | not run |")
  assert lines[header + 3].startswith("| Ours (Simulation) | ")
  table = _load(paths, "success_table.json")
  assert table["methods"] == ["maple", "imp-hrl"] and table["tasks"] == ["toy", "wipe"]
  assert table["cells"]["maple"]["wipe"] is None


def test_report_numbers_equal_impjax_metrics(report):
  results, _, paths = report
  table = _load(paths, "success_table.json")
  force = _load(paths, "max_force.json")
  comp = _load(paths, "compositionality.json")
  curves = _load(paths, "learning_curves.json")
  for r in results:
    m = r["method"]
    s = 100 * np.asarray(r["success"]["per_seed"])
    np.testing.assert_allclose(table["cells"][m]["toy"]["mean"], s.mean())
    np.testing.assert_allclose(table["cells"][m]["toy"]["std"], s.std())

    f = metrics.max_force_stats(
      np.ravel(r["force"]["max_contact_force"]), np.ravel(r["force"]["success"])
    )
    got = force["toy"][m]
    assert got["successful_episodes"] == f.count
    np.testing.assert_allclose(got["mean_stiffness"], np.mean(r["mean_stiffness"], axis=0))
    if f.count:
      np.testing.assert_allclose([got["mean"], got["std"]], [f.mean, f.std])

    per_seed = [
      metrics.compositionality(seqs, r["atomic_ids"]) if seqs else None for seqs in r["sequences"]
    ]
    assert comp["toy"][m]["per_seed"] == pytest.approx(per_seed)
    assert comp["toy"][m]["samples"] == r["samples"]

    raw = np.asarray(r["curve"]["episode_return"], float)
    norm = [metrics.normalize_curve(c, raw.min(), raw.max()) for c in raw]
    _, mean, std = metrics.mean_std_over_seeds(norm)
    lc = curves["toy"][m]
    np.testing.assert_allclose(lc["mean"], mean)
    np.testing.assert_allclose(lc["std"], std)
    steps = np.asarray(r["curve"]["env_steps"], float)
    conv = metrics.convergence_time(steps, mean)
    wall = metrics.convergence_time(np.mean(r["curve"]["walltime"], axis=0), mean)
    assert lc["convergence"]["index"] == conv.index
    assert lc["convergence"]["env_steps"] == pytest.approx(conv.step)
    assert lc["convergence"]["wall_s"] == pytest.approx(wall.step)
    succ = np.asarray(r["curve"]["episode_success"], float)  # [seeds, evals]
    np.testing.assert_allclose(lc["success_mean"], succ.mean(axis=0))
    np.testing.assert_allclose(lc["success_std"], succ.std(axis=0))
  # The hand-made maple curve: normalised by its own range, converged where it reaches 2.
  assert curves["toy"]["maple"]["convergence"]["index"] == 2


def test_ablation_report(report):
  results, out, _ = report
  cases = []
  for m in reproduce.ABLATION_METHODS:
    r = copy.deepcopy(results[0])
    r["method"] = m
    cases.append(r)
  paths = reproduce.write_report(cases, os.path.join(out, "ablation"), ablation=True)
  rows = _load(paths, "ablation.json")["methods"]
  assert list(rows) == list(reproduce.ABLATION_METHODS)
  with open(paths["ablation.png"], "rb") as f:
    assert f.read(8) == PNG
  assert "Case 1" in open(paths["ablation.md"]).read()


def _args(**kw):
  p = argparse.ArgumentParser()
  reproduce.add_arguments(p)
  args = p.parse_args([])
  for k, v in kw.items():
    setattr(args, k, v)
  return args


def test_task_resolution_and_cli_errors(report, capsys):
  _, out, _ = report
  assert reproduce.resolve_tasks(["lift", "wipe"], ["lift"]) == (["lift"], ["wipe"])
  with pytest.raises(ValueError, match="unknown task"):
    reproduce.resolve_tasks(["lfit"], ["lift"])
  assert reproduce.run(_args(tasks="lfit")) == 2
  assert "unknown task" in capsys.readouterr().err
  assert reproduce.run(_args(methods="mapl")) == 2
  # Bad overrides stop before any training, naming the valid options.
  assert reproduce.run(_args(tasks="door", env=["solver_iters=2"])) == 2
  assert "--env: unknown env option 'solver_iters'" in capsys.readouterr().err
  assert reproduce.run(_args(tasks="door", sac=["batch=64"])) == 2
  err = capsys.readouterr().err
  assert "--sac:" in err and "batch_size" in err.split("valid options:")[1]
  assert reproduce.run(_args(report_only=True, out=os.path.join(out, "empty"))) == 2
  assert reproduce.run(_args(report_only=True, out=out)) == 0


def test_options_a_suite_fixes_are_refused_with_it_and_suite_options_without_it(capsys):
  """`--suite cpu --seeds 2` would silently train the suite's three seeds: refused, naming the
  flags; `--jobs`/`--suite-only`/`--export` without `--suite` mean nothing: refused too."""
  assert reproduce.run(_args(suite="cpu", seeds=2, num_envs=8)) == 2
  err = capsys.readouterr().err
  assert "not taken with --suite: --seeds, --num-envs (" in err and "--suite-only" in err
  assert reproduce.run(_args(suite="cpu", time_limit=60.0)) == 2
  assert "not taken with --suite: --time-limit (" in capsys.readouterr().err
  assert reproduce.run(_args(jobs=4, export="docs/x")) == 2
  assert "taken only with --suite NAME: --export, --jobs" in capsys.readouterr().err
  # What a suite takes passes this check (and fails later only on its own merits).
  args = _args(suite="cpu", suite_only="door", jobs=2, out="o", no_progress=True, env=["a=1"])
  assert reproduce.misplaced_options(args) == []


def test_stop_at_success_and_time_limit(tmp_path):
  """Early stops: a reached target ends training at the first eval and is recorded as the
  time-to-success; a zero time limit ends it after one epoch (treated as the last one)."""
  kw = dict(TOY, seeds=[0], num_epochs=6, eval_every=2, force_episodes=8, comp_runs=2)
  # Target 0: reached by any policy at the first eval (epoch 2), so training stops there.
  r = reproduce.run_experiment(ENV, CFG, success_target=0.0, stop_at_success=True, **kw)
  assert len(r["curve"]["env_steps"]) == 1
  assert r["time_to_success"]["env_steps"] == [r["curve"]["env_steps"][0]]
  assert r["time_to_success"]["walltime"] == [r["curve"]["walltime"][0][0]]
  # An unreachable target without stopping: all 3 evals run and nothing is reached.
  r = reproduce.run_experiment(ENV, CFG, success_target=1.5, **kw)
  assert len(r["curve"]["env_steps"]) == 3
  assert r["time_to_success"]["env_steps"] == [None]
  # A zero time limit: one epoch, then the final eval.
  r = reproduce.run_experiment(ENV, CFG, time_limit_s=0.0, **kw)
  prefill = CFG.prefill_steps(8) * 8
  assert r["curve"]["env_steps"] == [prefill + CFG.rollout_steps(8) * 8]
  out = str(tmp_path)
  reproduce.save_result(out, r)
  paths = reproduce.write_report(reproduce.load_results(out), out)
  table = open(paths["time_to_success.md"]).read()
  assert "| toy | imp-hrl |" in table and "0/1" in table


def test_cut_off_final_eval_is_finished_from_saved_params(tmp_path):
  """A run cut off after training keeps a pending result (curves, time-to-success) that the
  report shows; finishing it from the saved params gives the uninterrupted run's result."""
  out = str(tmp_path)
  params_dir = os.path.join(out, "params", "toy-imp-hrl")
  kw = dict(TOY, seeds=[0], num_epochs=2, eval_every=1, force_episodes=8, comp_runs=2)
  pending: dict = {}
  full = reproduce.run_experiment(
    ENV, CFG, params_dir=params_dir, on_trained=lambda r: pending.update(copy.deepcopy(r)), **kw
  )
  assert pending["final_eval"] == "pending" and full["final_eval"] == "done"
  assert pending["curve"] == full["curve"] and pending["time_to_success"] == full["time_to_success"]
  assert np.isnan(pending["success"]["per_seed"]).all()

  reproduce.save_result(out, pending)
  paths = reproduce.write_report(reproduce.load_results(out), out)
  assert "| Ours (Simulation) | n/a |" in open(paths["success_table.md"]).read()
  assert "| toy | imp-hrl |" in open(paths["time_to_success.md"]).read()
  assert (
    _load(paths, "learning_curves.json")["toy"]["imp-hrl"]["env_steps"]
    == (full["curve"]["env_steps"])
  )

  params = reproduce.load_seed_params(params_dir, ENV, CFG, num_seeds=1)
  done = reproduce.final_evaluation(
    ENV, CFG, pending, params, num_control_steps=TOY["num_control_steps"],
    success_episodes=TOY["success_episodes"], force_episodes=8, comp_runs=2,
  )  # fmt: skip
  assert json.dumps(done, sort_keys=True) == json.dumps(full, sort_keys=True)

"""The learning regression suite: a fixed set of training runs, resumable, with their evals.

``impjax reproduce --suite cpu`` trains every run of ``SUITES["cpu"]`` (Lift and Door x IMP-HRL
and MAPLE x seeds 0, 1, 2, on a small CPU) one after the other, each as an ``impjax train`` run
folder under ``--out`` (default ``runs/suite-cpu``), then evaluates it on 100 fresh episodes
(``impjax eval RUN --episodes 100`` -> ``eval.json``, plus the env steps and wall-clock to the
first curve eval at 90 %). Run it again after an interruption: finished runs are skipped, an
interrupted one resumes from its last checkpoint. ``--export DIR`` copies what a reader needs
(config.json, metrics.jsonl, the final params/, eval.json; no checkpoints, no TensorBoard) to
``DIR/<task>-<method>-s<seed>/`` and writes ``DIR/summary.md``, the table of docs/results.md.

``--suite gpu`` is the same for all four tasks at GPU sizes (the device issue). Its Wipe and
Cleanup budgets (3M env steps) take over an hour per run at the ~600 env steps/s a 128-env run
keeps on an H100, longer than one 30-minute device lease: run them where a GPU can be held.

``--jobs N`` trains up to N runs at once, each in its own ``impjax reproduce --suite NAME
--suite-only RUN`` process with its log in ``OUT/RUN.log``: at 128 envs one run leaves most of a
GPU idle (six such processes on one H100 each kept 500-880 env steps/s, docs/results.md), and on
a CPU one job per core or two. On a GPU each job gets ``0.9 / N`` of its memory
(``XLA_PYTHON_CLIENT_MEM_FRACTION``) unless that is set already.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import shutil
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from typing import Any

from impjax.validation import frozen

TARGET = 0.9  # the suite's success threshold (time-to-90 %, and >= 90 % final)
EVAL_EPISODES = 100
CURVE_EPISODES = 32  # episodes per curve eval (and per confirmation eval)

# CPU: the `cpu` SAC preset at 32 envs (2 shared cores). GPU: `fast` at 128 envs per seed with
# four SGD steps per 16 env steps and LayerNorm critics.
GPU_SAC = {"updates_per_epoch": 512, "prefill_env_steps": 16384, "q_layer_norm": True}


@dataclasses.dataclass(frozen=True)
class SuiteRun:
  task: str
  method: str
  seed: int
  num_envs: int
  env_steps: int  # budget (low-level env steps, prefill included)
  preset: str
  sac_overrides: dict[str, Any]
  stop_at_success: float = 0.95  # stop training at this curve-eval success (32 episodes)
  # ... reached by this many curve evals in a row. 1 for every record so far; with 1 and no
  # confirmation, Lift runs ended at 86-90 % on 100 fresh episodes after curve evals of 97 %
  # (session 12).
  stop_patience: int = 1
  # ... and then by 3 more evals of 32 fresh episodes, pooled (`with_stop_confirmation`). A
  # policy at 90 % passes both about 1 eval in 200, one at 95 % about 1 in 4 (binomial). Since
  # session 13; the Door records and Lift's s0/s1 records of session 12 stopped without it.
  stop_confirm_evals: int = 3
  # Env overrides of an ablation of the suite (`reproduce --suite cpu --env KEY=VALUE`): the
  # same runs, recorded in config.json, so a resume keeps them.
  env_overrides: dict[str, Any] = dataclasses.field(default_factory=dict)

  @property
  def name(self) -> str:
    return f"{self.task}-{self.method}-s{self.seed}"


def _grid(tasks, num_envs, env_steps, preset, sac) -> list[SuiteRun]:
  return [
    SuiteRun(t, m, s, num_envs, env_steps, preset, dict(sac))
    for t in tasks
    for m in ("imp-hrl", "maple")
    for s in (0, 1, 2)
  ]


SUITES: dict[str, list[SuiteRun]] = {
  # Door first: minutes per run on 2 cores; Lift takes one to two hours per run there.
  "cpu": _grid(("door", "lift"), 32, 1_000_000, "cpu", {}),
  "gpu": _grid(("door", "lift", "wipe", "cleanup"), 128, 3_000_000, "fast", GPU_SAC),
}


def run_config(run: SuiteRun) -> dict[str, Any]:
  """The run folder's config.json fields (as `impjax train` writes them)."""
  return dict(
    task=run.task,
    method=run.method,
    preset=run.preset,
    num_envs=run.num_envs,
    seed=run.seed,
    env_steps=run.env_steps,
    eval_every=None,
    eval_every_steps=None,
    eval_envs=CURVE_EPISODES,
    env_overrides=dict(run.env_overrides),
    sac_overrides=dict(run.sac_overrides),
  )


def time_to_target(rows: list[dict], target: float = TARGET) -> tuple[float | None, float | None]:
  """(env steps, wall-clock s) at the first curve eval with success >= target."""
  from impjax.metrics import first_reaching
  from impjax.run_logging import curve_evals

  evals = curve_evals(rows)
  return first_reaching(
    [r["training/env_steps"] for r in evals],
    [r.get("training/walltime_total", r.get("training/walltime", 0.0)) for r in evals],
    [r["eval/episode_success"] for r in evals],
    target,
  )


def finished_result(run_dir: str) -> dict[str, Any] | None:
  """The suite's eval.json of ``run_dir`` (with the training figures) if the suite trained and
  evaluated it; None otherwise, also for one a plain ``impjax eval`` wrote into a run still in
  training."""
  try:
    with open(os.path.join(run_dir, "eval.json")) as f:
      result = json.load(f)
  except (OSError, ValueError):
    return None
  return result if "env_steps_trained" in result else None


def finished(run_dir: str) -> bool:
  """Whether the suite trained and evaluated ``run_dir`` (`finished_result`)."""
  return finished_result(run_dir) is not None


def variant_differences(
  cfg: dict[str, Any], requested: dict[str, Any], sac_requested: dict[str, Any] | None = None
) -> dict[str, tuple]:
  """The settings in which the run a folder's config.json (`cfg`) records differs from the
  suite variant's, ``{key: (recorded, expected)}`` (``None`` where one side has no value): the
  env settings, and under ``sac_overrides`` the SAC overrides if they differ from
  `sac_requested` (none when not given; a record without them had none).

  The coupling's settings are not compared for a method without it (MAPLE, case1).

  Expected: the `requested` overrides, and today's defaults for the settings every run records
  (`checkpoint.RECORDED_ENV_KEYS`; legacy records' values filled in as
  `checkpoint.recorded_env_overrides` does), so a run begun under another default (the
  coupling before it changed) is not resumed as today's. Values compared frozen, as the configs
  compare them (config.json gives tuples back as lists)."""
  import envs_mjx
  from envs_mjx import base
  from impjax import checkpoint, methods, train_run

  recorded = checkpoint.recorded_env_overrides(cfg)
  task = cfg.get("task")
  expected = dict(requested)
  if task in envs_mjx.names():
    defaults = envs_mjx.default_config(task, **requested)
    expected = train_run.with_recorded_defaults(requested, defaults)
  # A recorded setting older records lack (Door's grasp range) is not compared.
  unrecorded = set(checkpoint.RECORDED_ENV_KEYS) - set(requested) - set(recorded)
  if not recorded.get("coupling_tax") and not expected.get("coupling_tax"):
    unrecorded.add("coupling_tax_weight")  # the tax's weight, unused with the tax off
  if "method" in cfg and not methods.get_method(cfg["method"]).coupling:
    # MAPLE and case1 score MAPLE's affordance: the coupling's settings do not reach them.
    unrecorded |= set(base.COUPLING_KEYS)
  keys = (set(recorded) | set(expected)) - unrecorded
  differences = {
    k: (recorded.get(k), expected.get(k))
    for k in sorted(keys)
    if k not in recorded or k not in expected or frozen(recorded[k]) != frozen(expected[k])
  }
  recorded_sac, sac_requested = cfg.get("sac_overrides") or {}, sac_requested or {}
  if frozen(recorded_sac) != frozen(sac_requested):
    differences["sac_overrides"] = (recorded_sac, sac_requested)
  return differences


def train_and_evaluate(run: SuiteRun, run_dir: str, *, progress: bool = True) -> dict[str, Any]:
  """Trains (or resumes) one suite run, then evaluates it; returns the eval.json contents."""
  from impjax import checkpoint, eval_cli, train_run
  from impjax.run_logging import logged_rows, read_metrics

  resume = checkpoint.latest_step(run_dir) is not None
  if not resume:
    if os.path.exists(run_dir):
      shutil.rmtree(run_dir)  # a run that died before its first checkpoint starts over
    cfg = run_config(run)
  else:
    cfg = checkpoint.read_config(run_dir)
    differences = variant_differences(cfg, run.env_overrides, run.sac_overrides)
    if differences:
      listed = ", ".join(f"{k} {a!r} (this suite: {b!r})" for k, (a, b) in differences.items())
      raise ValueError(
        f"{run_dir} was started with other settings: {listed}; it is another variant "
        "(or began under an earlier default): give this suite its own --out"
      )
  rows = logged_rows(run_dir)
  done_training = rows and (
    rows[-1].get("training/stopped_early") or rows[-1].get("training/env_steps", 0) >= run.env_steps
  )
  if not done_training:
    code = train_run.train_run(
      cfg,
      run_dir,
      resume=resume,
      progress=progress,
      stop_at_success=run.stop_at_success,
      stop_patience=run.stop_patience,
      stop_confirm_evals=run.stop_confirm_evals,
    )
    if code != 0:
      raise RuntimeError(f"training {run.name} stopped with exit code {code}")
  result = eval_cli.evaluate_run(run_dir, EVAL_EPISODES)
  rows = read_metrics(run_dir)
  steps, seconds = time_to_target(rows)
  last = rows[-1]
  result.update(
    task=run.task,
    method=run.method,
    seed=run.seed,
    env_steps_to_90=steps,
    seconds_to_90=seconds,
    seconds_to_success=seconds,
    env_steps_trained=last.get("training/env_steps"),
    seconds_trained=last.get("training/walltime_total", last.get("training/walltime")),
    stop_rule=dict(
      success=run.stop_at_success, patience=run.stop_patience, confirm_evals=run.stop_confirm_evals
    ),
  )
  checkpoint.write_json(os.path.join(run_dir, "eval.json"), result, indent=2)
  return result


def export_run(run_dir: str, dest: str) -> None:
  """config.json, metrics.jsonl, the final params/<epoch>/ (policy and temperatures only: what
  `impjax eval` reads, `checkpoint.save_policy_params`) and eval.json into `dest`."""
  import orbax.checkpoint as ocp

  from impjax import checkpoint

  if os.path.exists(dest):
    shutil.rmtree(dest)
  os.makedirs(dest)
  for name in ("config.json", "metrics.jsonl", "eval.json", "startup.json"):
    src = os.path.join(run_dir, name)
    if os.path.exists(src):
      shutil.copy2(src, dest)
  step = checkpoint.latest_step(run_dir, "params")
  if step is not None:
    src = os.path.abspath(os.path.join(run_dir, "params", str(step)))
    checkpoint.verify(src)
    saved = ocp.StandardCheckpointer().restore(src)  # no target: the tree as it was saved
    checkpoint.save_policy_params(dest, step, saved["policy"], saved["log_alpha"])


def _fmt(x: Any, unit: str = "", missing: str = "n/a") -> str:
  if x is None or (isinstance(x, float) and not math.isfinite(x)):
    return missing
  return f"{x:,.0f}{unit}"


def summary_table(results: list[dict[str, Any]]) -> str:
  """Markdown: one row per run (steps and wall-clock to 90 %, final success, force, f_comp)."""
  lines = [
    "| run | env steps to 90 % | wall-clock to 90 % | env steps trained | final success "
    "(100 episodes) | max force, successes (N) | f_comp | critics, temperature cap | stop "
    "| primitive frame | grasp z (m) | stiffness coupling |",
    "|---|---:|---:|---:|---:|---:|---:|---|---|---|---|---|",
  ]
  for r in results:
    force = (
      f"{r['max_force_mean']:.0f} ± {r['max_force_std']:.0f}"
      if math.isfinite(r.get("max_force_mean", math.nan))
      else "n/a"
    )
    comp = r.get("compositionality", math.nan)
    lines.append(
      f"| {r['task']}-{r['method']}-s{r['seed']} "
      f"| {_fmt(r['env_steps_to_90'], missing='not reached')} "
      f"| {_fmt(r['seconds_to_90'], ' s', 'not reached')} | {_fmt(r['env_steps_trained'])} "
      f"| {100 * r['success_rate']:.0f} % | {force} "
      f"| {comp:.2f} |".replace("nan", "n/a")
      + f" {r.get('sac_label', 'n/a')} | {stop_label(r)} | {r.get('frame_label', 'n/a')} "
      f"| {r.get('grasp_label', 'n/a')} | {r.get('coupling_label', 'n/a')} |"
    )
  return "\n".join(lines) + "\n"


def pooled_forces(results: list[dict[str, Any]]) -> dict[tuple[str, str], dict[str, float]]:
  """Max force over the successful episodes of every seed of a (task, method), pooled as one
  sample (the paper's figure averages its evaluation runs): ``{(task, method): {mean, std,
  episodes, runs}}`` from each eval.json's success count, mean and std (population)."""
  groups: dict[tuple[str, str], list[tuple[int, float, float]]] = {}
  for r in results:
    n = round(r["success_rate"] * r["episodes"]) if "episodes" in r else 0
    if n and math.isfinite(r.get("max_force_mean", math.nan)):
      groups.setdefault((r["task"], r["method"]), []).append(
        (n, r["max_force_mean"], r["max_force_std"])
      )
  out = {}
  for key, rows in groups.items():
    total = sum(n for n, _, _ in rows)
    mean = sum(n * m for n, m, _ in rows) / total
    second = sum(n * (sd**2 + m**2) for n, m, sd in rows) / total
    out[key] = dict(
      mean=mean, std=math.sqrt(max(second - mean**2, 0.0)), episodes=total, runs=len(rows)
    )
  return out


def pooled_force_table(results: list[dict[str, Any]]) -> str:
  """Markdown: `pooled_forces` per task, IMP-HRL beside MAPLE."""
  pooled = pooled_forces(results)
  lines = [
    "| task | method | runs | successful episodes | max force, pooled (N) |",
    "|---|---|---:|---:|---:|",
  ]
  for (task, method), p in sorted(pooled.items()):
    lines.append(
      f"| {task} | {method} | {p['runs']} | {p['episodes']} | {p['mean']:.0f} ± {p['std']:.0f} |"
    )
  return "\n".join(lines) + "\n"


def stop_label(result: dict[str, Any]) -> str:
  """The early stop a run's eval.json recorded: 'curve 95 %' or 'curve 95 % + 3 x 32 fresh'.
  Records before session 13 carry no ``stop_rule``: every one stopped at its first curve eval
  >= 95 % (SuiteRun's default then, patience 1, no confirmation)."""
  rule = result.get("stop_rule") or {"success": 0.95, "patience": 1, "confirm_evals": 0}
  label = f"curve {100 * rule['success']:.0f} %"
  if rule["patience"] > 1:
    label += f" x{rule['patience']} in a row"
  if rule["confirm_evals"]:
    label += f" + {rule['confirm_evals']} x {CURVE_EPISODES} fresh"
  return label


def sac_label(cfg: dict[str, Any]) -> str:
  """'LayerNorm, no cap' / 'plain, cap 2': the critics and temperature cap a run's config.json
  recorded (the suite's records span a change of the `cpu` preset)."""
  sac = cfg.get("sac") or {}
  if "q_layer_norm" not in sac:
    return "n/a"
  cap = sac.get("max_alpha")
  return f"{'LayerNorm' if sac['q_layer_norm'] else 'plain'}, " + (
    "no cap" if cap is None else f"cap {cap:g}"
  )


def frame_label(cfg: dict[str, Any]) -> str:
  """'table' / 'world': the primitive frame a run's config.json says it trained in (records
  before the frame was recorded trained in 'world')."""
  from impjax import checkpoint

  return checkpoint.recorded_env_overrides(cfg).get("primitive_frame", "n/a")


def grasp_label(cfg: dict[str, Any]) -> str:
  """'0.815-0.84': the grasp range's heights a run's config.json says it trained with (Lift
  records before it was recorded: MAPLE's 0.8-0.85); 'default' where nothing says (the other
  tasks' records before it was recorded, whose range never changed)."""
  from impjax import checkpoint

  bounds = checkpoint.recorded_env_overrides(cfg).get("grasp_push_xyz_bounds")
  return "default" if bounds is None else f"{bounds[0][2]:g}-{bounds[1][2]:g}"


def coupling_label(cfg: dict[str, Any]) -> str:
  """'w 0.3, unscored too' / 'w 0.1' (', tax on placed' with `coupling_tax`, '... w 0.1' with
  its own `coupling_tax_weight`, ', unscored
  bonus' with `coupling_unscored_bonus`, ', bonus box x0.5' where `coupling_box_scale` is not 1):
  the stiffness coupling a run's config.json says it
  trained with (records before it was recorded: w = 0.1, scored primitives only); 'none' for
  a method without it (MAPLE)."""
  from impjax import checkpoint, methods

  if "method" not in cfg or not methods.get_method(cfg["method"]).coupling:
    return "none" if "method" in cfg else "n/a"
  env = checkpoint.recorded_env_overrides(cfg)
  if "coupling_weight" not in env:
    return "n/a"
  label = f"w {env['coupling_weight']:g}" + (", unscored too" if env["couple_unscored"] else "")
  if env.get("coupling_tax"):
    tax_w = env.get("coupling_tax_weight")
    label += ", tax on placed" + ("" if tax_w is None else f" w {tax_w:g}")
  if env.get("coupling_unscored_bonus"):
    label += ", unscored bonus"
  scale, decay = env.get("coupling_box_scale", 1.0), env.get("coupling_box_decay")
  if scale != 1.0 or decay is not None:
    label += f", bonus box x{scale:g}" + ("" if decay is None else f" decay {decay:g}")
  return label


def run_labels(run_dir: str) -> dict[str, str]:
  """The summary's per-run set-up labels, from one read of the run folder's config.json."""
  from impjax import checkpoint

  try:
    cfg = checkpoint.read_config(run_dir)
  except (OSError, ValueError):
    return {"sac_label": "n/a", "frame_label": "n/a", "grasp_label": "n/a", "coupling_label": "n/a"}
  return {
    "sac_label": sac_label(cfg),
    "frame_label": frame_label(cfg),
    "grasp_label": grasp_label(cfg),
    "coupling_label": coupling_label(cfg),
  }


def job_command(name: str, run: SuiteRun, out: str, progress: bool) -> list[str]:
  """The command line of one `--jobs` worker: this suite's `run` alone, in its own process."""
  argv = [sys.executable, "-m", "impjax.cli", "reproduce", "--suite", name]
  argv += ["--suite-only", run.name, "--out", out]
  for key, value in run.env_overrides.items():
    argv += ["--env", f"{key}={json.dumps(value)}"]
  for key, value in run.sac_overrides.items():  # the suite's own and an ablation's
    argv += ["--sac", f"{key}={json.dumps(value)}"]
  return argv + ([] if progress else ["--no-progress"])


def _launch(argv: list[str], log_path: str, env: dict[str, str]) -> subprocess.Popen:
  with open(log_path, "a") as log:  # the child keeps its own copy of the descriptor
    return subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT, env=env)


def run_jobs(
  name: str,
  runs: Sequence[SuiteRun],
  out: str,
  jobs: int,
  progress: bool = True,
  launch: Callable[[list[str], str, dict[str, str]], Any] | None = None,
  poll_s: float = 5.0,
) -> list[str]:
  """Trains `runs` in up to `jobs` worker processes at once; returns the names that failed.

  Each worker is `job_command(...)` with its output in ``out/<run>.log``; a run already
  finished is not started again (the workers skip it too).
  """
  launch = launch or _launch
  # Not `jax.default_backend()`: starting JAX here would preallocate the GPU in this process,
  # which only waits. The variable is read by GPU clients alone, so it is harmless on a CPU.
  env = dict(os.environ)
  env.setdefault("XLA_PYTHON_CLIENT_MEM_FRACTION", f"{0.9 / jobs:.3f}")
  os.makedirs(out, exist_ok=True)
  todo = [r for r in runs if not finished(os.path.join(out, r.name))]
  active: dict[str, Any] = {}
  failed: list[str] = []
  while todo or active:
    while todo and len(active) < jobs:
      run = todo.pop(0)
      log = os.path.join(out, f"{run.name}.log")
      print(f"{run.name}: started (log {log})", flush=True)
      active[run.name] = launch(job_command(name, run, out, progress), log, env)
    for run_name, proc in list(active.items()):
      code = proc.poll()
      if code is None:
        continue
      del active[run_name]
      if code != 0 or not finished(os.path.join(out, run_name)):
        failed.append(run_name)
        print(f"{run_name}: worker exited with code {code} (see its log)", flush=True)
      else:
        print(f"{run_name}: finished", flush=True)
    if active:
      time.sleep(poll_s)
  return failed


def run_suite(
  name: str,
  out: str | None = None,
  export: str | None = None,
  only: str | None = None,
  progress: bool = True,
  jobs: int = 1,
  poll_s: float = 5.0,
  env_overrides: dict[str, Any] | None = None,
  sac_overrides: dict[str, Any] | None = None,
) -> int:
  """Runs (or continues) suite `name`; `only` filters runs by name prefix (e.g. 'door');
  `jobs` > 1 trains that many runs at once in worker processes (`run_jobs`); `env_overrides`
  and `sac_overrides` run the suite's ablation with those env / SAC settings on top of each
  run's own (give it its own `out`)."""
  if name not in SUITES:
    raise ValueError(f"unknown suite {name!r}; valid suites: {', '.join(SUITES)}")
  if not (isinstance(jobs, int) and jobs >= 1):
    raise ValueError(f"--jobs must be a positive integer, got {jobs!r}")
  out = out or os.path.join("runs", f"suite-{name}")
  runs = [r for r in SUITES[name] if only is None or r.name.startswith(only)]
  if env_overrides:
    import envs_mjx

    for task in {r.task for r in runs}:
      envs_mjx.default_config(task, **env_overrides)  # a bad key or value fails here
    runs = [dataclasses.replace(r, env_overrides=dict(env_overrides)) for r in runs]
  if sac_overrides:
    from impjax.agents import config as sac_config

    runs = [
      dataclasses.replace(r, sac_overrides={**r.sac_overrides, **sac_overrides}) for r in runs
    ]
    for run in runs:  # a bad key or value fails here, before any training
      sac_config.get_config(run.preset, **run.sac_overrides)
  if not runs:
    raise ValueError(f"no run of suite {name!r} starts with {only!r}")
  failed = run_jobs(name, runs, out, jobs, progress, poll_s=poll_s) if jobs > 1 else []
  results = []
  for i, run in enumerate(runs):
    run_dir = os.path.join(out, run.name)
    if run.name in failed:
      continue
    result = finished_result(run_dir)
    if result is not None:
      print(f"[{i + 1}/{len(runs)}] {run.name}: done ({100 * result['success_rate']:.0f} %)")
    else:
      print(f"[{i + 1}/{len(runs)}] {run.name}: training in {run_dir}", flush=True)
      t0 = time.time()
      result = train_and_evaluate(run, run_dir, progress=progress)
      print(
        f"[{i + 1}/{len(runs)}] {run.name}: {100 * result['success_rate']:.0f} % on "
        f"{EVAL_EPISODES} episodes, 90 % at {_fmt(result['env_steps_to_90'])} env steps "
        f"({time.time() - t0:.0f} s this session)",
        flush=True,
      )
    results.append({**result, **run_labels(run_dir)})
    if export:
      export_run(run_dir, os.path.join(export, run.name))
      write_summary(name, export)
  print(summary_table(results))
  if failed:
    print(f"failed: {', '.join(failed)} (their logs are in {out}; run again to resume them)")
    return 1
  return 0


def write_summary(name: str, export: str) -> str:
  """`export/summary.md`: every run of suite `name` exported there so far (from their
  eval.json, in the suite's order), not only the runs of this invocation."""
  rows = []
  for run in SUITES[name]:
    path = os.path.join(export, run.name, "eval.json")
    if os.path.exists(path):
      with open(path) as f:
        rows.append({**json.load(f), **run_labels(os.path.join(export, run.name))})
  table = summary_table(rows)
  if rows:
    table += "\nMax force over every seed's successful episodes, pooled:\n\n"
    table += pooled_force_table(rows)
  with open(os.path.join(export, "summary.md"), "w") as f:
    f.write(table)
  write_curves(name, export)
  return table


def write_curves(name: str, export: str) -> str | None:
  """`export/curves.png`: every exported run's eval success against env steps, one panel per
  task, one line per run, the suite's 90 % as a dotted line (None if no run has an eval)."""
  from impjax import plots
  from impjax.run_logging import curve_evals, read_metrics

  panels: dict[str, dict[str, dict[str, Any]]] = {}
  for run in SUITES[name]:
    run_dir = os.path.join(export, run.name)
    if not os.path.exists(os.path.join(run_dir, "metrics.jsonl")):
      continue
    evals = curve_evals(read_metrics(run_dir))
    if not evals:
      continue
    x = [r["training/env_steps"] for r in evals]
    y = [r["eval/episode_success"] for r in evals]
    panels.setdefault(run.task, {})[f"{run.method} s{run.seed}"] = dict(
      x=x, mean=y, std=[0.0] * len(y), target=TARGET
    )
  if not panels:
    return None
  path = os.path.join(export, "curves.png")
  plots.learning_curves(panels, path=path, ylabel=f"eval success ({CURVE_EPISODES} episodes)")
  return path

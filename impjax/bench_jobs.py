"""``impjax bench --jobs N``: the bench in worker processes that share one device.

Compilation dominates ``bench --all`` on a GPU: 20-30 s per function, four functions per task
and batch size (control scan, primitive call, raw and replayed ``mjx.step``), 4 tasks x 8
batch sizes, about an hour in one process, which compiles one function at a time. Here each
worker (one task and a share of its batch sizes) compiles on its own CPU core, and every
timed section takes one file lock (`bench.timing_lock`), so the device runs one measurement at
a time as in a single process. The lock holder also stops the other workers (SIGSTOP, then
SIGCONT; ``--no-pause`` lets them run): the first run without that lost up to half of some
figures to the neighbours' compiles and device work (docs/benchmarks.md).
End-to-end training rows hold the lock for the whole run (they compile inside their first
epoch). MuJoCo C's rollout uses every CPU thread, so this parent times it after all workers
have exited, from the reset states the workers saved (the same 8 resets, tiled).
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import os
import pathlib
import signal
import subprocess
import sys
import tempfile
import time
import types
from typing import Any


@dataclasses.dataclass(frozen=True)
class WorkerSpec:
  task: str
  sizes: tuple[int, ...]
  train_sizes: tuple[int, ...]
  sac: bool  # this worker times the task's SAC updates

  @property
  def name(self) -> str:
    return f"{self.task}-" + "_".join(map(str, self.sizes + self.train_sizes))


def plan(tasks: list[str], sizes: list[int], train_sizes: list[int], jobs: int) -> list[WorkerSpec]:
  """Splits each task's batch sizes (and training sizes) round-robin over ``jobs // tasks``
  workers, so every worker of a task has about as many compiles; one per task times SAC."""
  per_task = max(1, jobs // max(1, len(tasks)))
  specs = []
  for task in tasks:
    for j in range(per_task):
      mine, train = tuple(sizes[j::per_task]), tuple(train_sizes[j::per_task])
      if mine or train:
        specs.append(WorkerSpec(task, mine, train, sac=j == 0 and bool(train_sizes)))
  return specs


def worker_argv(args: argparse.Namespace, spec: WorkerSpec, part: pathlib.Path, lock: str):
  """The ``impjax.bench`` command line of one worker (one task, its batch sizes)."""
  argv = [sys.executable, "-m", "impjax.bench", "--task", spec.task]
  argv += ["--num-envs", ",".join(map(str, spec.sizes))]
  argv += ["--train-envs", ",".join(map(str, spec.train_sizes)) or "none"]
  if args.overhead_envs is not None:
    argv += ["--overhead-envs", args.overhead_envs]
  argv += ["--steps", str(args.steps), "--repeats", str(args.repeats)]
  argv += ["--budget-s", str(args.budget_s), "--sgd-steps", str(args.sgd_steps)]
  argv += ["--seed", str(args.seed), "--backend", args.backend, "--no-c"]
  argv += ["--timing-lock", lock, "--json", str(part)]
  argv += ["--save-reset", str(part.with_suffix(".npz"))]
  argv += ["--plot", str(part.with_suffix(".png"))]
  if args.no_primitive:
    argv.append("--no-primitive")
  if not spec.sac:
    argv.append("--no-sac")
  for kv in args.env:
    argv += ["--env", kv]
  return argv


def _tail(path: pathlib.Path, lines: int = 15) -> str:
  try:
    return "\n".join(path.read_text(errors="replace").splitlines()[-lines:])
  except OSError:
    return ""


def _write_pids(path: pathlib.Path | None, procs: list[subprocess.Popen]) -> None:
  if path is not None:
    tmp = path.with_suffix(".tmp")
    tmp.write_text("".join(f"{p.pid}\n" for p in procs))
    tmp.replace(path)


def _resume_if_unlocked(lock: str, procs: list[subprocess.Popen]) -> None:
  """SIGCONT every worker unless one holds the lock: a worker that died while timing must not
  leave the others stopped (with the lock free, nobody is stopped on purpose)."""
  import fcntl

  from impjax import bench

  with open(lock, "a") as f:
    try:
      fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
      return
    try:
      bench.signal_pids([p.pid for p in procs], signal.SIGCONT)
    finally:
      fcntl.flock(f, fcntl.LOCK_UN)


def run_workers(
  argvs: dict[str, list[str]], workdir: pathlib.Path, jobs: int, lock: str, pause: bool = True
) -> list[str]:
  """Runs the commands, ``jobs`` at a time, logs in ``workdir/NAME.log``; names that failed.

  With ``pause`` the running workers' pids go to ``LOCK.pids``, and the worker that holds the
  timing lock stops the others (`bench.timing_lock`). Ctrl-C stops every worker; what they
  measured so far is in their JSON files.
  """
  from tqdm import tqdm

  from impjax import bench

  env = dict(os.environ)
  pids_file = pathlib.Path(lock + ".pids") if pause else None
  pending = list(argvs)
  running: dict[str, tuple[subprocess.Popen, Any]] = {}
  failed: list[str] = []
  bar = tqdm(total=len(argvs), desc="bench workers", unit="worker", file=sys.stderr)
  try:
    while pending or running:
      while pending and len(running) < jobs:
        name = pending.pop(0)
        log = open(workdir / f"{name}.log", "w")  # noqa: SIM115 (closed when it exits)
        # Launched with the lock held, so a worker that is timing now cannot miss the newcomer
        # in LOCK.pids (it would compile unpaused beside the timing); waits for that timing.
        with bench.file_lock(lock) if pause else contextlib.nullcontext():
          running[name] = (subprocess.Popen(argvs[name], stdout=log, stderr=log, env=env), log)
          _write_pids(pids_file, [p for p, _ in running.values()])
        bar.set_postfix_str(" ".join(running))
      for name, (proc, log) in list(running.items()):
        if proc.poll() is None:
          continue
        log.close()
        del running[name]
        _write_pids(pids_file, [p for p, _ in running.values()])
        if pause:
          _resume_if_unlocked(lock, [p for p, _ in running.values()])
        bar.set_postfix_str(" ".join(running), refresh=False)
        bar.update(1)
        if proc.returncode != 0:
          failed.append(name)
          tqdm.write(f"worker {name} failed (exit {proc.returncode}); its log ends:")
          tqdm.write(_tail(workdir / f"{name}.log"))
      time.sleep(0.5)
  finally:
    procs = [p for p, _ in running.values()]
    bench.signal_pids([p.pid for p in procs], signal.SIGCONT)  # a stopped one ignores SIGTERM
    for proc, log in running.values():  # interrupted: stop the rest
      proc.terminate()
      proc.wait()
      log.close()
    bar.close()
  return failed


def merge_rows(parts: list[pathlib.Path], tasks: list[str]) -> list[dict[str, Any]]:
  """The workers' rows (without their emitter-guard rows), ordered by task and batch size."""
  rows = []
  for part in parts:
    if part.exists():
      rows += [r for r in json.loads(part.read_text())["rows"] if r["task"] in tasks]
  learner = ("sac", "train")
  return sorted(rows, key=lambda r: (tasks.index(r["task"]), r["backend"] in learner,
                                     r["num_envs"]))  # fmt: skip


def c_baseline_rows(
  args: argparse.Namespace, tasks: list[str], overrides: dict, mjx_rows: list[dict], workdir
) -> list[dict[str, Any]]:
  """MuJoCo C (one thread; ``mujoco.rollout`` over each measured batch) from saved resets."""
  import numpy as np

  import envs_mjx
  from impjax import bench

  rows = []
  for task in tasks:
    saved = sorted(workdir.glob(f"{task}-*.npz"))
    if not saved:
      continue
    env = envs_mjx.make(task, **overrides)
    with np.load(saved[0]) as z:
      qpos, qvel = z["qpos"], z["qvel"]

    def states(n, qpos=qpos, qvel=qvel):
      idx = np.arange(n) % qpos.shape[0]  # as bench._tile
      return types.SimpleNamespace(data=types.SimpleNamespace(qpos=qpos[idx], qvel=qvel[idx]))

    rows.append(bench._row(task, "mujoco-c", 1, **bench.bench_c_step(env, states(1), args)))
    done = sorted(
      r["num_envs"] for r in mjx_rows
      if r["task"] == task and r["backend"] == "mjx" and "error" not in r
    )  # fmt: skip
    for n in done:
      print(f"{task} x{n}: mujoco.rollout")
      r = bench.bench_c_rollout(env, states(n), n, args)
      rows.append(bench._row(task, "mujoco-c-rollout", n, **r))
  return rows


def run(args: argparse.Namespace) -> int:
  # Workers allocate device memory as they go; the default (75 % of it up front, per
  # process) would leave nothing for the second worker.
  os.environ.setdefault("XLA_PYTHON_CLIENT_PREALLOCATE", "false")
  from impjax import bench

  overrides, tasks, sizes, device = bench.start(args)
  train_sizes = bench.train_batch_sizes(args, sizes)
  rows = [bench.guard_row()]

  specs = plan(tasks, sizes, train_sizes, args.jobs)
  if args.json is not None:
    workdir = args.json.parent / f"{args.json.stem}.jobs"
  else:
    workdir = pathlib.Path(tempfile.mkdtemp(prefix="impjax-bench-"))
  workdir.mkdir(parents=True, exist_ok=True)
  for stale in [*workdir.glob("*.json"), *workdir.glob("*.npz"), *workdir.glob("*.pids")]:
    stale.unlink()  # a rerun into the same folder must not merge an old run's rows
  lock = str(workdir / "timing.lock")
  parts = {s.name: workdir / f"{s.name}.json" for s in specs}
  argvs = {s.name: worker_argv(args, s, parts[s.name], lock) for s in specs}
  print(f"{len(specs)} workers, {args.jobs} at a time; logs in {workdir}/")
  interrupted = False

  def stop(signum, frame):  # a `timeout` or kill: still merge and save what the workers kept
    raise KeyboardInterrupt

  signal.signal(signal.SIGTERM, stop)
  try:
    failed = run_workers(argvs, workdir, args.jobs, lock, pause=not args.no_pause)
  except KeyboardInterrupt:
    interrupted, failed = True, list(argvs)
  rows += merge_rows(list(parts.values()), tasks)
  bench.save_json(args.json, device, overrides, rows, complete=False)
  if interrupted:
    print(f"interrupted: kept {len(rows)} rows in {args.json}", file=sys.stderr)
    return 130
  if not args.no_c:
    rows += c_baseline_rows(args, tasks, overrides, rows, workdir)
  rc = bench.finish(args, device, overrides, rows, complete=not failed)
  if failed:
    print(f"{len(failed)} worker(s) failed: {', '.join(failed)} (logs in {workdir}/)")
    return 1
  return rc

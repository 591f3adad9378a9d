"""The bench's bookkeeping: cross-row ratios and the JSON it keeps when cut off (no timing)."""

import json
import pathlib

from impjax import bench, bench_cli


def _rows():
  return [
    bench._row("lift", "mujoco-c", 1, physics_steps_per_s=50.0),
    bench._row("lift", "mjx", 8, physics_steps_per_s=200.0, control_steps_per_s=10.0),
    bench._row("lift", "mjx-raw", 8, physics_steps_per_s=300.0),
    bench._row("lift", "mjx-replay", 8, physics_steps_per_s=220.0),
    bench._row("lift", "mujoco-c-rollout", 8, physics_steps_per_s=400.0),
  ]


def test_ratios_by_hand():
  rows = _rows()
  bench.annotate_ratios(rows)
  env = rows[1]
  assert env["ratio_vs_c_mj_step"] == 200.0 / 50.0
  assert env["ratio_vs_c_rollout"] == 200.0 / 400.0
  assert env["controller_overhead"] == 300.0 / 200.0
  assert env["overhead_same_trajectory"] == 220.0 / 200.0
  # Ratios belong to the controlled rows only.
  assert "controller_overhead" not in rows[2] and "overhead_same_trajectory" not in rows[3]


def test_partial_json_then_complete(tmp_path):
  path = tmp_path / "out" / "bench.json"
  rows = _rows()[:3]
  bench.save_json(path, "cpu", {"inverse": "lapack"}, rows, complete=False)
  first = json.loads(path.read_text())
  assert first["complete"] is False and len(first["rows"]) == 3
  assert first["rows"][1]["controller_overhead"] == 1.5
  assert "overhead_same_trajectory" not in first["rows"][1]  # no replay row yet
  rows = rows + _rows()[3:]
  bench.save_json(path, "cpu", {"inverse": "lapack"}, rows, complete=True)
  final = json.loads(path.read_text())
  assert final["complete"] is True and len(final["rows"]) == 5
  assert final["env_overrides"] == {"inverse": "lapack"}
  assert final["rows"][1]["overhead_same_trajectory"] == 1.1
  assert not list(tmp_path.glob("out/*.tmp"))
  bench.save_json(None, "cpu", {}, rows, complete=True)  # no --json: nothing to do


# ---- bench --jobs: the plan, the workers' command lines and the merge (no timing) ----------
def _parser():
  import argparse

  p = argparse.ArgumentParser()
  bench.add_arguments(p)
  return p


def test_jobs_plan_splits_sizes_round_robin():
  from impjax import bench_jobs

  sizes = [1, 4, 16, 64, 256, 1024, 4096, 16384]
  specs = bench_jobs.plan(["lift", "door"], sizes, [1, 16384], jobs=4)
  assert [(s.task, s.sizes, s.train_sizes, s.sac) for s in specs] == [
    ("lift", (1, 16, 256, 4096), (1,), True),
    ("lift", (4, 64, 1024, 16384), (16384,), False),
    ("door", (1, 16, 256, 4096), (1,), True),
    ("door", (4, 64, 1024, 16384), (16384,), False),
  ]
  # Every (task, size) is measured exactly once, however many jobs.
  for jobs in (1, 2, 3, 8, 40):
    specs = bench_jobs.plan(["lift", "door"], sizes, [], jobs)
    got = sorted((s.task, n) for s in specs for n in s.sizes)
    assert got == sorted((t, n) for t in ("lift", "door") for n in sizes)
    assert not any(s.sac for s in specs)  # no training sizes: no SAC row either
  assert len(bench_jobs.plan(["lift"], [1, 4], [], jobs=8)) == 2  # no empty workers


def test_worker_argv_parses_back_to_the_workers_share(tmp_path):
  from impjax import bench_jobs

  args = _parser().parse_args(
    ["--all", "--jobs", "4", "--steps", "7", "--overhead-envs", "16384", "--no-primitive",
     "--env", "solver_iterations=2", "--seed", "3"]
  )  # fmt: skip
  spec = bench_jobs.WorkerSpec("door", (4, 1024), (), sac=False)
  part = tmp_path / f"{spec.name}.json"
  argv = bench_jobs.worker_argv(args, spec, part, str(tmp_path / "lock"))
  assert argv[1:3] == ["-m", "impjax.bench"]
  w = _parser().parse_args(argv[3:])
  assert (w.task, w.all, w.jobs, w.steps, w.seed) == ("door", False, 1, 7, 3)
  assert bench._size_list(w.num_envs, [], "--num-envs") == [4, 1024]
  assert bench.train_batch_sizes(w, [4, 1024]) == []  # "none", not the --all default
  assert bench._size_list(w.overhead_envs, [4, 1024], "--overhead-envs") == [16384]
  assert w.no_primitive and w.no_c and w.no_sac and w.env == ["solver_iterations=2"]
  assert w.timing_lock == str(tmp_path / "lock") and w.json == part
  assert w.save_reset == part.with_suffix(".npz")


def test_merge_rows_drops_worker_guards_and_orders(tmp_path):
  from impjax import bench_jobs

  guard = bench._row("hinge-chain-8", "mjx-kinematics", 1)
  a = [guard, bench._row("door", "mjx", 64), bench._row("door", "train", 64)]
  b = [guard, bench._row("door", "mjx", 4), bench._row("lift", "mjx", 1)]
  for name, rows in (("a", a), ("b", b)):
    bench.save_json(tmp_path / f"{name}.json", "cpu", {}, rows, complete=True)
  missing = tmp_path / "never-written.json"  # a worker that died before its first row
  rows = bench_jobs.merge_rows(
    [tmp_path / "a.json", missing, tmp_path / "b.json"], ["lift", "door"]
  )
  assert [(r["task"], r["backend"], r["num_envs"]) for r in rows] == [
    ("lift", "mjx", 1), ("door", "mjx", 4), ("door", "mjx", 64), ("door", "train", 64),
  ]  # fmt: skip


def test_timing_lock_excludes_a_second_holder(tmp_path, monkeypatch):
  import fcntl

  monkeypatch.setattr(bench, "TIMING_LOCK", str(tmp_path / "lock"))
  with bench.timing_lock():
    with open(tmp_path / "lock", "a") as other:  # as another worker would
      try:
        fcntl.flock(other, fcntl.LOCK_EX | fcntl.LOCK_NB)
        held = False
      except BlockingIOError:
        held = True
  assert held
  with open(tmp_path / "lock", "a") as other:  # released on exit
    fcntl.flock(other, fcntl.LOCK_EX | fcntl.LOCK_NB)


def _state(pid: int) -> str:
  with open(f"/proc/{pid}/stat") as f:
    return f.read().rsplit(")", 1)[1].split()[0]  # R, S, T (stopped), ...


def test_timing_lock_stops_the_other_workers_meanwhile(tmp_path, monkeypatch):
  import subprocess
  import sys
  import time

  lock = str(tmp_path / "lock")
  peer = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
  try:
    pathlib.Path(lock + ".pids").write_text(f"{peer.pid}\n999999999\n")  # one pid long gone
    monkeypatch.setattr(bench, "TIMING_LOCK", lock)
    assert bench.peer_pids(lock) == [peer.pid, 999999999]
    with bench.timing_lock():
      time.sleep(0.2)
      assert _state(peer.pid) == "T"
    time.sleep(0.2)
    assert _state(peer.pid) != "T"
  finally:
    peer.kill()
    peer.wait()


def test_bad_task_sizes_and_env_are_clear_errors(capsys):
  import pytest

  for argv, match in (
    (["--task", "lfit"], "unknown task 'lfit'; valid tasks: .*lift"),
    (["--num-envs", "1,sixty"], "--num-envs wants positive batch sizes"),
    (["--num-envs", "0"], "--num-envs wants positive batch sizes"),
    (["--jobs", "2", "--task", "lfit"], "unknown task 'lfit'"),
    (["--env", "solver_iters=2"], "--env: unknown env option 'solver_iters'; .*solver_iterations"),
    (["--all", "--env", "beta"], "--env: env override 'beta' is not KEY=VALUE"),
    (["--jobs", "2", "--env", "nope=1"], "--env: unknown env option 'nope'"),
  ):
    with pytest.raises(SystemExit, match=match):
      bench_cli.run(_parser().parse_args(argv))
  with pytest.raises(SystemExit, match="--train-envs wants"):
    bench.train_batch_sizes(_parser().parse_args(["--train-envs", "x"]), [1])


def test_all_takes_explicit_batch_sizes():
  # --all walks 1..16384 unless --num-envs names the sizes (one device call at the best batch).
  assert bench._batch_sizes(_parser().parse_args(["--all", "--num-envs", "16384"])) == [16384]
  assert bench._batch_sizes(_parser().parse_args(["--all", "--max-envs", "4"])) == [1, 4]
  assert bench._batch_sizes(_parser().parse_args([])) == [1, 64, 1024]


def test_no_worker_starts_while_another_times(tmp_path, monkeypatch):
  # A worker launched during a timing would compile unpaused beside it: the parent waits.
  import sys
  import threading
  import time

  from impjax import bench_jobs

  lock = str(tmp_path / "lock")
  monkeypatch.setattr(bench, "TIMING_LOCK", lock)
  started = tmp_path / "started"
  record = f"import time; open({str(started)!r}, 'w').write(repr(time.time()))"
  argv = [sys.executable, "-c", record]
  released = []

  def time_something():
    with bench.timing_lock():
      time.sleep(1.0)
      released.append(time.time())

  timer = threading.Thread(target=time_something)
  timer.start()
  time.sleep(0.2)  # the timing holds the lock now
  assert bench_jobs.run_workers({"w": argv}, tmp_path, jobs=1, lock=lock) == []
  timer.join()
  assert float(started.read_text()) >= released[0]

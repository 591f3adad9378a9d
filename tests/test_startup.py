"""The start-up breakdown: phases, their XLA share, and where the first epoch ends."""

from __future__ import annotations

import pytest

from impjax import _compile_cache, startup


def test_breakdown_phases_and_first_epoch(monkeypatch):
  clock = iter([10.0, 12.0, 15.0, 20.0, 26.0])  # build, init, epoch 1, eval, training
  stats = iter(
    [
      _compile_cache.CompileStats(programs=1, compile_s=0.5),
      _compile_cache.CompileStats(programs=3, compile_s=2.5, cache_hits=1),
      _compile_cache.CompileStats(programs=4, compile_s=6.5, cache_hits=2),
      _compile_cache.CompileStats(programs=5, compile_s=7.0, cache_hits=2),
      _compile_cache.CompileStats(programs=5, compile_s=7.0, cache_hits=2),
    ]
  )
  monkeypatch.setattr(startup.time, "time", lambda: next(clock))
  monkeypatch.setattr(startup._compile_cache, "compile_stats", lambda: next(stats))
  timer = startup.StartupTimer(t0=9.0)
  for phase in ("build", "init", "init", "epoch 1", "eval", "training"):
    timer.enter(phase)
  assert timer.done and not timer.enter("eval")  # nothing after start-up counts
  b = timer.breakdown()
  rows = {r["phase"]: r for r in b["phases"]}
  assert list(rows) == ["python + imports", "build", "init", "epoch 1", "eval"]
  assert rows["init"]["seconds"] == pytest.approx(3.0)
  assert rows["init"]["compile_s"] == pytest.approx(4.0) and rows["init"]["cache_hits"] == 1
  assert rows["epoch 1"]["programs"] == 1
  assert b["first_epoch_s"] == pytest.approx(20.0 - 9.0)  # where the eval began
  assert b["total_s"] == pytest.approx(26.0 - 9.0)
  assert "start-up 17.0 s" in timer.describe()


def test_a_later_run_in_the_same_process_counts_from_its_own_start(monkeypatch):
  # The suite trains several runs in one process: the second run's start-up must not include
  # the first run's time or compiles (it once reported "python + imports 2050 s").
  clock = iter([100.0, 101.0, 103.0, 110.0, 115.0])  # timer made, build, init, epoch 1, training
  before = _compile_cache.CompileStats(programs=104, compile_s=9.0, cache_hits=104)
  stats = iter(
    [
      before,
      before,
      _compile_cache.CompileStats(programs=105, compile_s=10.0, cache_hits=105),
      _compile_cache.CompileStats(programs=106, compile_s=12.5, cache_hits=106),
      _compile_cache.CompileStats(programs=107, compile_s=15.0, cache_hits=107),
    ]
  )
  monkeypatch.setattr(startup.time, "time", lambda: next(clock))
  monkeypatch.setattr(startup._compile_cache, "compile_stats", lambda: next(stats))
  timer = startup.StartupTimer()
  for phase in ("build", "init", "epoch 1", "training"):
    timer.enter(phase)
  b = timer.breakdown()
  rows = {r["phase"]: r for r in b["phases"]}
  assert list(rows) == ["build", "init", "epoch 1"]
  assert rows["build"]["programs"] == 1 and rows["epoch 1"]["compile_s"] == pytest.approx(2.5)
  assert b["first_epoch_s"] == pytest.approx(15.0) and b["total_s"] == pytest.approx(15.0)
  assert b["summary"].startswith("3 XLA programs in 6.0 s")

"""Where a run's first minutes go: phases timed with the XLA compile time and cache hits in each.

`StartupTimer.enter(phase)` is called at each phase boundary (the CLI's set-up steps, then
`train(status_fn=...)`'s "init", "prefill", "epoch 1", "eval"); the first "training" ends the
start-up. `breakdown()` gives, per phase, wall-clock seconds, the seconds XLA spent compiling or
loading programs, and how many came from the persistent cache.
"""

from __future__ import annotations

import time
from typing import Any

from impjax import _compile_cache

# What a phase is doing, for the progress bar while it runs (compiling the first time).
PHASE_LABELS = {
  "build": "building the env",
  "init": "compiling + initialising",
  # The prefill runs the epoch program with its updates off, so it compiles that program
  # (a prefill that is not whole epochs' rollouts compiles one of its own).
  "prefill": "compiling the epoch + prefilling the replay",
  "epoch 1": "the first training epoch",
  "eval": "evaluating",
}


class StartupTimer:
  """Records phases until `done`. Give `t0`, the process's start of work, for a process's first
  run (its time before the first phase is the "python + imports" row); without it the timer
  starts now and counts only the compiles after that (a later run in the same process)."""

  def __init__(self, t0: float | None = None):
    self.from_process_start = t0 is not None
    self.t0 = time.time() if t0 is None else t0
    self.stats0 = (
      _compile_cache.CompileStats() if self.from_process_start else _compile_cache.compile_stats()
    )
    self.phases: list[tuple[str, float, _compile_cache.CompileStats]] = []
    self.done = False
    self._end: tuple[float, _compile_cache.CompileStats] | None = None

  def enter(self, phase: str) -> bool:
    """Starts `phase` (ends start-up at "training"); True if this changed the phase."""
    if self.done or (self.phases and self.phases[-1][0] == phase):
      return False
    now, stats = time.time(), _compile_cache.compile_stats()
    if phase == "training":
      self.done, self._end = True, (now, stats)
      return True
    self.phases.append((phase, now, stats))
    return True

  def label(self, phase: str) -> str:
    cache = "cache on" if _compile_cache.active_cache_dir() else "cache off"
    return f"{PHASE_LABELS.get(phase, phase)} ({cache})"

  def breakdown(self) -> dict[str, Any]:
    """{'total_s', 'phases': [{'phase', 'seconds', 'compile_s', 'programs', 'cache_hits'}],
    'cache_dir', 'summary'}; an unfinished start-up ends now."""
    end_t, end_stats = self._end or (time.time(), _compile_cache.compile_stats())
    marks = [*self.phases, ("end", end_t, end_stats)]
    rows = []
    if self.from_process_start and self.phases and self.phases[0][1] > self.t0:
      first = self.phases[0]
      rows.append(_row("python + imports", self.t0, first[1], self.stats0, first[2]))
    for (name, t, stats), (_, t_next, stats_next) in zip(marks, marks[1:], strict=False):
      rows.append(_row(name, t, t_next, stats, stats_next))
    # The first training epoch ends where the phase after "epoch 1" begins (an eval, or the
    # training that follows it).
    names = [m[0] for m in marks]
    first_epoch = None
    if "epoch 1" in names:
      first_epoch = marks[names.index("epoch 1") + 1][1] - self.t0
    return {
      "total_s": end_t - self.t0,
      "first_epoch_s": first_epoch,
      "phases": rows,
      "cache_dir": _compile_cache.active_cache_dir(),
      "summary": end_stats.since(self.stats0).summary(),
    }

  def describe(self) -> str:
    """One line: 'start-up 41 s: build 3.1 s, init 2.0 s (compile 1.8 s), ...; <summary>'."""
    b = self.breakdown()
    parts = []
    for r in b["phases"]:
      extra = f" (XLA {r['compile_s']:.1f} s" if r["programs"] else ""
      if r["programs"]:
        extra += f", {r['cache_hits']}/{r['programs']} from cache)"
      parts.append(f"{r['phase']} {r['seconds']:.1f} s{extra}")
    return f"start-up {b['total_s']:.1f} s: " + ", ".join(parts) + f"; {b['summary']}"


def _row(name, t, t_next, stats, stats_next) -> dict[str, Any]:
  return {
    "phase": name,
    "seconds": t_next - t,
    "compile_s": stats_next.compile_s - stats.compile_s,
    "programs": stats_next.programs - stats.programs,
    "cache_hits": stats_next.cache_hits - stats.cache_hits,
  }

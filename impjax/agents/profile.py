"""Where a training epoch's time goes: a cheap per-epoch breakdown and a jax.profiler trace.

`train(..., profile_dir=DIR)` drives a `LoopProfiler` (`NULL_PROFILER`, which does nothing,
otherwise). While training it blocks on every epoch's output so the epoch program's own time
(`epoch_s`: dispatch to ready) is separated from the rest of the loop iteration (`host_s`:
metrics to host, params copy, eval, checkpoints, Python; `eval_s` and `checkpoint_s` are shown
apart too), counts XLA compiles inside the epoch call after the first epoch (`recompiles`: a
retrace would show here) and elsewhere in the loop (`loop_compiles`, e.g. the evaluator's first
compile), and records a `jax.profiler` trace of `trace_epochs` epochs after the first under
`DIR/trace`. After the last epoch it times the epoch's two halves alone, the same `lax.scan`s
the epoch runs (jitted, each on a fresh copy of the state, blocked): a rollout chunk (control
steps + masked replay insertion) and an update chunk (replay sampling + SGD steps), times
`num_chunks` (`rollout_s`, `update_s`), and the update chunk's replay sampling alone
(`sample_s`). Everything goes to `DIR/profile.json`.

`rollout_s + update_s` against `epoch_s` says whether the fused epoch costs what its parts do;
`host_s` against `epoch_s` says how much of the wall-clock the device sits idle.
`impjax.agents.train.profile_training(env, config, num_envs=...)` runs a short training to get
the breakdown.
"""

from __future__ import annotations

import contextlib
import json
import os
import statistics
import time
from collections.abc import Callable, Iterator
from typing import Any

import jax
import jax.numpy as jnp

from impjax import _compile_cache


class NullProfiler:
  """The profiler of an unprofiled run: every hook does nothing (and blocks on nothing)."""

  enabled = False

  def epoch_start(self, index: int) -> None:
    pass

  def device_done(self, out: Any) -> None:
    pass

  @contextlib.contextmanager
  def span(self, name: str) -> Iterator[None]:
    yield

  def epoch_end(self) -> None:
    pass

  def finish(self, programs: dict[str, Callable], state: Any, sizes: dict[str, Any]) -> None:
    pass


NULL_PROFILER = NullProfiler()


def time_program(
  fn: Callable[[Any], Any], state: Any, repeats: int = 3, fresh_copy: bool = True
) -> float:
  """Median seconds of `fn(state)` (blocked), after one untimed call that compiles.

  With `fresh_copy` every call gets its own copy of `state` (made outside the timing), so `fn`
  may donate its argument and the caller's `state` stays valid.
  """

  def copy() -> Any:
    return jax.block_until_ready(jax.tree.map(jnp.copy, state)) if fresh_copy else state

  jax.block_until_ready(fn(copy()))
  times = []
  for _ in range(max(1, repeats)):
    arg = copy()
    t = time.perf_counter()
    jax.block_until_ready(fn(arg))
    times.append(time.perf_counter() - t)
  return statistics.median(times)


class LoopProfiler(NullProfiler):
  """Per-epoch timings of the training loop, a trace of a few epochs, the chunk timings."""

  enabled = True

  def __init__(self, out_dir: str, trace_epochs: int = 2, repeats: int = 3):
    self.out_dir = out_dir
    self.trace_dir = os.path.join(out_dir, "trace")
    self.trace_epochs = trace_epochs
    self.repeats = repeats
    self.epochs: list[dict[str, float]] = []
    self._tracing = False
    self._traced = 0
    self._cur: dict[str, float] = {}
    os.makedirs(out_dir, exist_ok=True)
    _compile_cache.listen()

  def epoch_start(self, index: int) -> None:
    """Before the epoch call; `index` counts epochs of this process (0: the compiling one)."""
    if index >= 1 and self._traced < self.trace_epochs and not self._tracing:
      jax.profiler.start_trace(self.trace_dir)
      self._tracing = True
    self._cur = {
      "index": index,
      "t0": time.perf_counter(),
      "programs0": _compile_cache.compile_stats().programs,
      "eval_s": 0.0,
      "checkpoint_s": 0.0,
    }

  def device_done(self, out: Any) -> None:
    """Right after the epoch call: waits for its outputs, so the rest of the loop is host time."""
    jax.block_until_ready(out)
    c = self._cur
    c["device_s"] = time.perf_counter() - c["t0"]
    c["programs1"] = _compile_cache.compile_stats().programs

  @contextlib.contextmanager
  def span(self, name: str) -> Iterator[None]:
    """Times a part of the loop iteration (`eval`, `checkpoint`) into the current epoch."""
    t = time.perf_counter()
    try:
      yield
    finally:
      self._cur[f"{name}_s"] = self._cur.get(f"{name}_s", 0.0) + time.perf_counter() - t

  def epoch_end(self) -> None:
    c = self._cur
    c["wall_s"] = time.perf_counter() - c["t0"]
    programs2 = _compile_cache.compile_stats().programs
    self.epochs.append(
      {
        "index": c["index"],
        "device_s": c["device_s"],
        "wall_s": c["wall_s"],
        "eval_s": c["eval_s"],
        "checkpoint_s": c["checkpoint_s"],
        "epoch_compiles": c["programs1"] - c["programs0"],
        "loop_compiles": programs2 - c["programs1"],
        "traced": self._tracing,
      }
    )
    if self._tracing:
      self._traced += 1
      if self._traced >= self.trace_epochs:
        self._stop_trace()

  def _stop_trace(self) -> None:
    if self._tracing:
      jax.profiler.stop_trace()
      self._tracing = False

  def summary(self, chunk_s: dict[str, float], sizes: dict[str, Any]) -> dict[str, Any]:
    """The breakdown: means over the steady epochs (after the first, not traced, nothing
    compiled in them), else over the epochs after the first, else the first."""
    later = [e for e in self.epochs if e["index"] >= 1]
    steady = [e for e in later if not e["traced"] and not e["epoch_compiles"] + e["loop_compiles"]]
    steady = steady or [e for e in later if not e["epoch_compiles"] + e["loop_compiles"]]
    steady = steady or later or self.epochs
    first = [e for e in self.epochs if e["index"] == 0]
    n_chunks = sizes["num_chunks"]

    def mean(key: str) -> float | None:
      return statistics.mean(e[key] for e in steady) if steady else None

    epoch_s, wall_s = mean("device_s"), mean("wall_s")
    out: dict[str, Any] = {
      **sizes,
      "device": str(jax.devices()[0].device_kind),
      "platform": jax.devices()[0].platform,
      "rollout_s": chunk_s["rollout_chunk"] * n_chunks,
      "update_s": chunk_s["update_chunk"] * n_chunks,
      "sample_s": chunk_s["sample_chunk"] * n_chunks,
      "epoch_s": epoch_s,
      "epoch_wall_s": wall_s,
      "host_s": None if wall_s is None else wall_s - epoch_s,
      "eval_s": mean("eval_s"),  # per epoch: evals amortised over the epochs between them
      "checkpoint_s": mean("checkpoint_s"),
      "first_epoch_s": first[0]["wall_s"] if first else None,
      "recompiles": sum(e["epoch_compiles"] for e in later),
      "loop_compiles": sum(e["loop_compiles"] for e in self.epochs),
      "epochs_measured": len(steady),
      "trace_dir": self.trace_dir if self._traced else None,
      "epochs": self.epochs,
    }
    parts = out["rollout_s"] + out["update_s"]
    # Positive: the fused epoch costs more than its parts alone (e.g. the chunk loop, or
    # parts that overlap badly); negative: fusion saves time.
    out["epoch_minus_parts_s"] = None if epoch_s is None else epoch_s - parts
    steps = sizes.get("env_steps_per_epoch")
    if steps and wall_s:
      out["env_steps_per_s"] = steps / wall_s
      out["env_steps_per_s_device_only"] = steps / epoch_s
    return out

  def finish(self, programs: dict[str, Callable], state: Any, sizes: dict[str, Any]) -> None:
    """Times the chunk `programs` (`name -> fn(state)`) alone; writes profile.json."""
    self._stop_trace()
    chunk_s = {name: time_program(fn, state, self.repeats) for name, fn in programs.items()}
    out = self.summary(chunk_s, sizes)
    with open(os.path.join(self.out_dir, "profile.json"), "w") as f:
      json.dump(out, f, indent=1)
    self.result = out


def make_profiler(profile_dir: str | None, trace_epochs: int = 2) -> NullProfiler:
  return NULL_PROFILER if profile_dir is None else LoopProfiler(profile_dir, trace_epochs)


def read_profile(profile_dir: str) -> dict[str, Any]:
  with open(os.path.join(profile_dir, "profile.json")) as f:
    return json.load(f)


def format_breakdown(p: dict[str, Any]) -> str:
  """One paragraph for a terminal."""

  def s(x: float | None) -> str:
    return "-" if x is None else f"{x:.3f} s"

  return (
    f"epoch ({p['num_envs']} envs, {p['env_steps_per_epoch']} env steps, "
    f"{p['updates_per_epoch']} SGD steps of {p['batch_size']}): wall {s(p['epoch_wall_s'])} = "
    f"device {s(p['epoch_s'])} + host {s(p['host_s'])} (eval {s(p['eval_s'])}, checkpoints "
    f"{s(p['checkpoint_s'])}); alone: rollout {s(p['rollout_s'])}, update {s(p['update_s'])} "
    f"(of which replay sampling {s(p['sample_s'])}); recompiles {p['recompiles']}, other "
    f"compiles in the loop {p['loop_compiles']}; first epoch {s(p['first_epoch_s'])}"
  )

"""JAX's persistent compilation cache, on by default, and a count of what it served.

MJX programs take minutes to compile on a small CPU; the cache turns a repeated run of the same
configuration into a disk read. Where it lives:

- ``IMPJAX_CACHE_DIR=DIR`` moves it, ``IMPJAX_CACHE_DIR=off`` turns it off;
- otherwise ``$XDG_CACHE_HOME/impjax/jax`` (default ``~/.cache/impjax/jax``);
- a user's own JAX setting (``JAX_COMPILATION_CACHE_DIR``, or ``jax.config`` set before
  ``import impjax``) wins over both.

Set through environment variables before JAX is imported (JAX reads them then), or through
``jax.config`` when JAX came first. ``compile_stats()`` counts compilations, cache hits and the
seconds spent, from JAX's monitoring events, so a progress line can say what the first silent
minutes were.
"""

from __future__ import annotations

import dataclasses
import os
import sys
import threading

# Entries smaller or faster to compile than this are not worth a disk round trip; every MJX
# program is far above both.
MIN_COMPILE_TIME_S = 0.0
MIN_ENTRY_SIZE_BYTES = 0


def cache_dir_setting() -> str | None:
  """The folder impjax would use (None: off), from ``IMPJAX_CACHE_DIR`` / ``XDG_CACHE_HOME``."""
  value = os.environ.get("IMPJAX_CACHE_DIR")
  if value is not None:
    if value.strip().lower() in ("off", "0", "none", "false", ""):
      return None
    return os.path.abspath(os.path.expanduser(value))
  base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
  return os.path.join(base, "impjax", "jax")


def configure_compilation_cache() -> str | None:
  """Turns the cache on unless the user set one or turned it off; returns the folder in use."""
  jax_started = "jax" in sys.modules
  if jax_started:
    import jax

    user_dir = jax.config.jax_compilation_cache_dir  # the user's (or an earlier import's)
  else:
    user_dir = os.environ.get("JAX_COMPILATION_CACHE_DIR")
  if user_dir:
    return user_dir
  path = cache_dir_setting()
  if path is None:
    return None
  if jax_started:
    jax.config.update("jax_compilation_cache_dir", path)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", MIN_COMPILE_TIME_S)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", MIN_ENTRY_SIZE_BYTES)
  else:
    os.environ["JAX_COMPILATION_CACHE_DIR"] = path
    os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", str(MIN_COMPILE_TIME_S))
    os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES", str(MIN_ENTRY_SIZE_BYTES))
  return path


def active_cache_dir() -> str | None:
  """The folder JAX will use now (None: the persistent cache is off)."""
  if "jax" in sys.modules:
    import jax

    return jax.config.jax_compilation_cache_dir or None
  return os.environ.get("JAX_COMPILATION_CACHE_DIR") or None


@dataclasses.dataclass
class CompileStats:
  """Counts since the process started (or since `reset`)."""

  programs: int = 0  # XLA programs compiled or loaded from the persistent cache
  compile_s: float = 0.0  # seconds spent on them (cache reads included)
  cache_hits: int = 0
  cache_writes: int = 0
  saved_s: float = 0.0  # compile time the hits saved (as recorded when they were written)

  def since(self, earlier: CompileStats) -> CompileStats:
    """The counts added after `earlier` (a snapshot of the same process)."""
    return CompileStats(
      programs=self.programs - earlier.programs,
      compile_s=self.compile_s - earlier.compile_s,
      cache_hits=self.cache_hits - earlier.cache_hits,
      cache_writes=self.cache_writes - earlier.cache_writes,
      saved_s=self.saved_s - earlier.saved_s,
    )

  def summary(self) -> str:
    """One line, e.g. '5 XLA programs in 41.0 s; cache: 3 hits (saved 120 s), 2 written'."""
    parts = [f"{self.programs} XLA program{'s' * (self.programs != 1)} in {self.compile_s:.1f} s"]
    if active_cache_dir() is None:
      parts.append("persistent cache off")
    else:
      parts.append(
        f"cache: {self.cache_hits} hit{'s' * (self.cache_hits != 1)} (saved {self.saved_s:.0f} s),"
        f" {self.cache_writes} written"
      )
    return "; ".join(parts)


_STATS = CompileStats()
_LOCK = threading.Lock()
_LISTENING = False


def _on_event(event: str, **_) -> None:
  with _LOCK:
    if event == "/jax/compilation_cache/cache_hits":
      _STATS.cache_hits += 1
    elif event == "/jax/compilation_cache/cache_misses":
      _STATS.cache_writes += 1


def _on_duration(event: str, duration: float, **_) -> None:
  with _LOCK:
    if event == "/jax/core/compile/backend_compile_duration":
      _STATS.programs += 1
      _STATS.compile_s += duration
    elif event == "/jax/compilation_cache/compile_time_saved_sec":
      _STATS.saved_s += max(duration, 0.0)


def listen() -> None:
  """Registers the monitoring listeners once (imports JAX)."""
  global _LISTENING
  if _LISTENING:
    return
  import jax.monitoring

  jax.monitoring.register_event_listener(_on_event)
  jax.monitoring.register_event_duration_secs_listener(_on_duration)
  _LISTENING = True


def compile_stats() -> CompileStats:
  """A copy of the counts so far (listening starts on the first call)."""
  listen()
  with _LOCK:
    return dataclasses.replace(_STATS)


def reset_compile_stats() -> None:
  with _LOCK:
    global _STATS
    _STATS = CompileStats()

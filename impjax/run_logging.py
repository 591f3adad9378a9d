"""A run folder's metrics: JSONL and TensorBoard (tensorboardX), one record per epoch, and the
bookkeeping a resumed run does on them (superseded records, best eval, walltime continuation)."""

from __future__ import annotations

import json
import math
import os


class RunLogger:
  def __init__(self, run_dir: str):
    os.makedirs(run_dir, exist_ok=True)
    self._jsonl = open(os.path.join(run_dir, "metrics.jsonl"), "a")
    try:
      from tensorboardX import SummaryWriter

      self._tb = SummaryWriter(os.path.join(run_dir, "tb"))
    except ImportError:  # TensorBoard logs are optional; JSONL is always written
      self._tb = None

  def log(self, step: int, metrics: dict) -> None:
    clean = {k: float(v) for k, v in metrics.items() if isinstance(v, (int, float))}
    self._jsonl.write(json.dumps({"env_steps": int(step), **clean}, allow_nan=True) + "\n")
    self._jsonl.flush()
    if self._tb is not None:
      for k, v in clean.items():
        if math.isfinite(v):
          self._tb.add_scalar(k, v, step)
      self._tb.flush()

  def close(self) -> None:
    self._jsonl.close()
    if self._tb is not None:
      self._tb.close()


def read_metrics(run_dir: str) -> list[dict]:
  """The records of metrics.jsonl; a last line cut short (the process was killed while writing
  it) is dropped, since the resumed run writes that epoch again."""
  path = os.path.join(run_dir, "metrics.jsonl")
  with open(path) as f:
    lines = [line for line in f if line.strip()]
  rows = []
  for i, line in enumerate(lines):
    try:
      rows.append(json.loads(line))
    except json.JSONDecodeError:
      if i < len(lines) - 1:
        raise
  return rows


class BestEval:
  """Tracks the best eval success; `take_improvement()` is True once after each new best.

  Training saves the parameters of that eval under `RUN/best/` (`impjax eval RUN --best`), so
  a run whose success later degrades keeps its best policy; `params/` keeps only the latest.
  """

  def __init__(self, best: float = -math.inf):
    self.best = best
    self._improved = False

  def update(self, success: float) -> None:
    if math.isfinite(success) and success > self.best:
      self.best, self._improved = float(success), True

  def take_improvement(self) -> bool:
    improved, self._improved = self._improved, False
    return improved


class LazyRunLogger:
  """The run's logs, opened at the first record: on resume only after `supersede_rows` has
  rewritten metrics.jsonl (a handle opened before would append to the replaced file)."""

  def __init__(self, out: str):
    self.out = out
    self._logger = None

  def log(self, env_steps: int, metrics: dict) -> None:
    if self._logger is None:
      self._logger = RunLogger(self.out)
    self._logger.log(env_steps, metrics)

  def close(self) -> None:
    if self._logger is not None:
      self._logger.close()


def logged_rows(out: str) -> list[dict]:
  """The run folder's metrics.jsonl records ([] before the first epoch)."""
  try:
    return read_metrics(out)
  except FileNotFoundError:
    return []


def supersede_rows(out: str, epoch: int) -> list[dict]:
  """On resume from ``epoch``: the log's records up to it; later ones move aside.

  Records of epochs after the checkpoint (the interrupted process got further than its last
  checkpoint) are re-run by the resumed process and would otherwise appear twice in
  metrics.jsonl. They are appended to metrics.superseded.jsonl, not deleted.
  """
  rows = logged_rows(out)
  kept = [r for r in rows if r.get("training/epoch", 0) <= epoch]
  later = [r for r in rows if r.get("training/epoch", 0) > epoch]
  if later:
    with open(os.path.join(out, "metrics.superseded.jsonl"), "a") as f:
      f.writelines(json.dumps(r, allow_nan=True) + "\n" for r in later)
    path = os.path.join(out, "metrics.jsonl")
    with open(path + ".tmp", "w") as f:
      f.writelines(json.dumps(r, allow_nan=True) + "\n" for r in kept)
    os.replace(path + ".tmp", path)
  return kept


def curve_evals(rows: list[dict]) -> list[dict]:
  """The records of ``rows`` (``read_metrics``) that hold a curve eval."""
  return [r for r in rows if "eval/episode_success" in r]


def best_success(rows: list[dict]) -> float:
  """The best eval success among logged records (-inf if none)."""
  values = [r["eval/episode_success"] for r in curve_evals(rows)]
  finite = [v for v in values if math.isfinite(v)]
  return max(finite) if finite else -math.inf


def walltime_at(rows: list[dict], epoch: int | None) -> float:
  """Total training wall-clock logged at ``epoch`` (the last record if that one is missing)."""
  at = [r for r in rows if r.get("training/epoch") == epoch] or rows[-1:]
  if not at:
    return 0.0
  r = at[-1]
  return float(r.get("training/walltime_total", r.get("training/walltime", 0.0)))

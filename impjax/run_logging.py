"""Metrics to JSONL and TensorBoard (tensorboardX), one record per epoch."""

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

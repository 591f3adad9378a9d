"""experiments.entropy_phase: when the running count of stage transitions reaches 1, 10, 50."""

from __future__ import annotations

from experiments import entropy_phase


def test_first_reached_counts_whole_batch_control_steps():
  # One entry per control step of a 4-env batch: the 1st hit comes in the 2nd step (8 env
  # steps), the 10th in the 4th (running totals 0, 1, 6, 11: 16 env steps), no 50th.
  assert entropy_phase._first_reached([0, 1, 5, 5], 4) == {"1": 8, "10": 16, "50": None}
  assert entropy_phase._first_reached([], 32) == {"1": None, "10": None, "50": None}
  assert entropy_phase._first_reached([50], 32) == {"1": 32, "10": 32, "50": 32}

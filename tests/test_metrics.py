"""Metrics against hand-computed values."""

import math
import warnings

import numpy as np
import pytest

from impjax import metrics

# --- compositionality ---------------------------------------------------------------------------


def test_levenshtein_classic():
  # kitten -> sitting: 2 substitutions + 1 insertion.
  kitten = [ord(c) for c in "kitten"]
  sitting = [ord(c) for c in "sitting"]
  assert metrics.levenshtein(kitten, sitting) == 3
  assert metrics.levenshtein([], [1, 2]) == 2
  assert metrics.levenshtein([1, 2, 3], [1, 2, 3]) == 0


def test_identical_sequences_score_one():
  seqs = [[3, 1, 1], [3, 1, 1], [3, 1, 1]]
  assert metrics.compositionality(seqs) == 1.0


def test_known_edit_distances():
  # One substitution in length 3: 1 - 1/3.
  assert metrics.compositionality([[0, 1, 2], [0, 1, 3]]) == pytest.approx(2 / 3)
  # Two insertions, normalised by the longer length 4: 1 - 2/4.
  assert metrics.compositionality([[0, 1], [0, 1, 2, 3]]) == pytest.approx(0.5)
  # Three sequences: pair distances 0, 2/2, 2/2 -> mean 2/3 -> score 1/3.
  assert metrics.compositionality([[1, 2], [1, 2], [3]]) == pytest.approx(1 / 3)


def test_atomic_tokens_never_match():
  # Without the atomic rule these are identical.
  assert metrics.compositionality([[0, 0], [0, 0]]) == 1.0
  # Atomic (id 0) tokens do not match each other: 2 substitutions over length 2.
  assert metrics.compositionality([[0, 0], [0, 0]], atomic_id=0) == 0.0
  # One atomic token among three: distance 1/3.
  assert metrics.compositionality([[2, 4, 1], [2, 4, 1]], atomic_id=4) == pytest.approx(2 / 3)
  # A set of atomic ids.
  assert metrics.compositionality([[5, 6], [5, 6]], atomic_id={5, 6}) == 0.0
  # Atomic id that does not occur changes nothing.
  assert metrics.compositionality([[1, 2], [1, 3]], atomic_id=0) == pytest.approx(0.5)


def test_fewer_than_two_sequences():
  assert metrics.compositionality([]) == 1.0
  assert metrics.compositionality([[1, 2, 3]]) == 1.0


def test_empty_sequences_pair():
  assert metrics.normalized_levenshtein([], []) == 0.0
  assert metrics.compositionality([[], [1]]) == 0.0


# --- convergence time ---------------------------------------------------------------------------


def test_convergence_reaches_and_stays():
  steps = np.arange(10)
  values = [0.0, 0.2, 0.5, 0.9, 0.96, 1.0, 1.0, 1.0, 1.0, 1.0]
  c = metrics.convergence_time(steps, values)
  assert c.index == 4 and c.step == 4.0 and c.plateau == 1.0


def test_convergence_ignores_an_early_spike():
  # Touches 1.0 at index 1, drops, then stays from index 3.
  c = metrics.convergence_time(np.arange(6), [0.0, 1.0, 0.5, 0.97, 1.0, 1.0])
  assert c.index == 3


def test_convergence_on_wall_clock_axis():
  seconds = np.array([0.0, 1.5, 3.1, 4.0, 7.25])
  c = metrics.convergence_time(seconds, [0.0, 0.1, 0.99, 1.0, 1.0])
  assert c.step == 3.1 and c.index == 2


def test_convergence_normalises_offset_curves():
  # Returns from -100 to -10: 95 % of the rise is -14.5.
  values = [-100.0, -50.0, -15.0, -14.0, -10.0, -10.0]
  c = metrics.convergence_time(np.arange(6) * 1000, values, plateau_frac=0.3)
  assert c.plateau == -10.0 and c.step == 3000.0


def test_convergence_smoothing():
  values = [0.0, 0.0, 0.0, 1.0, 1.0, 1.0, 1.0]
  assert metrics.convergence_time(np.arange(7), values).index == 3
  # Centred 3-window: [0, 0, 1/3, 2/3, 1, 1, 1] -> first index >= 0.95 is 4.
  assert metrics.convergence_time(np.arange(7), values, smooth=3).index == 4


def test_convergence_target_never_reached_and_flat():
  c = metrics.convergence_time(np.arange(3), [0.0, 0.5, 0.8], target=1.0)
  assert c.index == -1 and math.isnan(c.step)
  flat = metrics.convergence_time(np.arange(4), [0.3, 0.3, 0.3, 0.3])
  assert flat.index == 0


def test_normalize_curve():
  np.testing.assert_allclose(metrics.normalize_curve([2.0, 4.0, 6.0]), [0.0, 0.5, 1.0])
  np.testing.assert_allclose(metrics.normalize_curve([2.0, 4.0], lo=0.0, hi=8.0), [0.25, 0.5])
  np.testing.assert_array_equal(metrics.normalize_curve([3.0, 3.0]), [0.0, 0.0])


def test_mean_std_over_seeds():
  grid, mean, std = metrics.mean_std_over_seeds([[0.0, 2.0], [2.0, 4.0]])
  np.testing.assert_allclose(grid, [0, 1])
  np.testing.assert_allclose(mean, [1.0, 3.0])
  np.testing.assert_allclose(std, [1.0, 1.0])
  # Different step grids are interpolated onto the overlap [0, 2].
  grid, mean, std = metrics.mean_std_over_seeds(
    [[0.0, 1.0, 2.0], [0.0, 4.0]], steps=[[0, 1, 2], [0, 2]]
  )
  np.testing.assert_allclose(grid, [0.0, 1.0, 2.0])
  np.testing.assert_allclose(mean, [0.0, 1.5, 3.0])
  np.testing.assert_allclose(std, [0.0, 0.5, 1.0])


# --- interaction force --------------------------------------------------------------------------


def test_max_force_only_over_successes():
  stats = metrics.max_force_stats([10.0, 20.0, 30.0, 1000.0], [1, 1, 0, 0])
  assert stats == (15.0, 5.0, 2)


def test_max_force_none_succeed_is_nan_without_warnings():
  with warnings.catch_warnings():
    warnings.simplefilter("error")
    stats = metrics.max_force_stats([10.0, 20.0], [False, False])
  assert math.isnan(stats.mean) and math.isnan(stats.std) and stats.count == 0


def test_max_force_ignores_nan_among_successes():
  stats = metrics.max_force_stats([4.0, np.nan, 8.0], [True, True, True])
  assert stats.mean == 6.0 and stats.count == 2


def test_first_reaching_success_target():
  steps, wall = [10, 20, 30, 40], [1.0, 2.0, 3.0, 4.0]
  assert metrics.first_reaching(steps, wall, [0.2, 0.85, 0.9, 1.0], 0.86) == (30.0, 3.0)
  # 17/20 = 0.85 reaches a 0.85 target despite float rounding; NaN points are skipped.
  assert metrics.first_reaching(steps, wall, [np.nan, 17 / 20, 0.0, 0.0], 0.85) == (20.0, 2.0)
  assert metrics.first_reaching(steps, wall, [0.1, 0.2, 0.3, 0.4], 1.0) == (None, None)


def test_reaches_target_tolerates_rounding_not_nan():
  assert metrics.reaches_target(17 / 20, 0.85) and metrics.reaches_target(1.0, 1.0)
  assert not metrics.reaches_target(0.84, 0.85) and not metrics.reaches_target(np.nan, 0.0)


def test_success_sketches_are_cut_at_the_first_success():
  """MAPLE's truncation: calls after the first success are not part of the sketch."""
  seq = np.array([[2, 1, 0, 0, 0, -1], [2, 1, -1, -1, -1, -1], [0, 0, 0, -1, -1, -1]])
  success = np.array([1.0, 1.0, 0.0])
  calls = np.array([2, 2, 0])
  assert metrics.success_sketches(seq, success, calls) == [[2, 1], [2, 1]]
  # grasp -> reach twice, then atomic jitter in one: the cut sketches agree perfectly.
  assert metrics.compositionality(metrics.success_sketches(seq, success, calls), [0]) == 1.0
  # Without the counts (old results) whole episodes are scored.
  assert metrics.success_sketches(seq, success) == [[2, 1, 0, 0, 0], [2, 1]]


def test_failed_sketches_are_whole_sequences_of_the_failed_episodes():
  rows = np.array([[0, 1, -1, -1], [2, -1, -1, -1], [1, 1, 1, 1], [-1, -1, -1, -1], [3, 0, -1, -1]])
  success = np.array([1.0, 0.0, 0.0, 0.0, 1.0])
  assert metrics.failed_sketches(rows, success) == [[2], [1, 1, 1, 1], []]
  assert metrics.failed_sketches(rows, success, limit=1) == [[2]]
  assert metrics.failed_sketches(rows, np.ones(5)) == []


def test_success_stop_wants_patience_evals_in_a_row():
  evals = [0.97, 0.78, 0.97, 0.96, 0.5]  # Lift IMP-HRL s1's pattern: a lucky eval, then a dip
  once = metrics.success_stop(0.95)
  assert [once({"eval/episode_success": x}) for x in evals[:1]] == [True]
  twice = metrics.success_stop(0.95, patience=2)
  assert [twice({"eval/episode_success": x}) for x in evals] == [False, False, False, True, False]
  assert metrics.success_stop(None) is None
  with pytest.raises(ValueError, match="at least 1"):
    metrics.success_stop(0.9, patience=0)


def test_stop_confirmation_runs_fresh_evals_only_once_the_target_is_reached():
  # A fake eval: the curve eval (small epochs) reads 0.97; confirmation keys read 0.9 / 1.0 / 0.8.
  confirm_reads = iter([0.9, 1.0, 0.8])
  calls = []

  def eval_fn(params, epoch):
    calls.append(epoch)
    success = 0.97 if epoch < 1000 else next(confirm_reads)
    if epoch == 3:
      success = 0.5
    return {"eval/episode_success": success, "eval/epoch_eval_time": 1.0}

  confirmed = metrics.with_stop_confirmation(eval_fn, 0.95, rounds=3)
  low = confirmed(None, 3)
  assert calls == [3] and metrics.CONFIRM_KEY not in low  # below target: no extra evals
  out = confirmed(None, 7)
  assert calls[1] == 7 and len(calls) == 5
  assert len(set(calls[2:])) == 3 and min(calls[2:]) > 10_000  # fresh keys, none a curve epoch
  assert out[metrics.CONFIRM_KEY] == pytest.approx(0.9)  # (0.9 + 1.0 + 0.8) / 3
  assert out["eval/confirm_rounds"] == 3.0 and out["eval/epoch_eval_time"] == 4.0
  assert out["eval/episode_success"] == 0.97  # the curve keeps its own eval
  # The stop reads the confirmation: 0.9 < 0.95, so a 0.97 curve eval does not stop ...
  stop = metrics.success_stop(0.95)
  assert not stop(out)
  # ... and a confirmation that reaches the target does.
  assert stop({"eval/episode_success": 0.97, metrics.CONFIRM_KEY: 0.96})
  assert metrics.with_stop_confirmation(eval_fn, None, 3) is eval_fn
  assert metrics.with_stop_confirmation(eval_fn, 0.9, 0) is eval_fn
  with pytest.raises(ValueError, match="at least 0"):
    metrics.with_stop_confirmation(eval_fn, 0.9, -1)

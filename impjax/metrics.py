"""Evaluation metrics (SPEC "Metrics and experiments"): compositionality, convergence time,
learning-curve helpers and interaction-force statistics.

Pure numpy on host arrays: these run once per evaluation on small data, so nothing here needs
to be traced or jitted. Pass ``jax.Array`` values freely; they are converted with ``np.asarray``.
"""

from __future__ import annotations

import itertools
import warnings
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any, NamedTuple

import numpy as np

# --- Compositionality ---------------------------------------------------------------------------


def _atomic_set(atomic_id: int | Iterable[int] | None) -> frozenset[int]:
  if atomic_id is None:
    return frozenset()
  if isinstance(atomic_id, int | np.integer):
    return frozenset({int(atomic_id)})
  return frozenset(int(a) for a in atomic_id)


def levenshtein(
  a: Sequence[int], b: Sequence[int], atomic_id: int | Iterable[int] | None = None
) -> int:
  """Edit distance (unit insert/delete/substitute) between two primitive sequences.

  Tokens in ``atomic_id`` never match anything, not even an equal atomic token: MAPLE treats
  each atomic call as a unique low-level action, so repeated atomic calls are not "structure".
  """
  atomic = _atomic_set(atomic_id)
  prev = list(range(len(b) + 1))
  for i, x in enumerate(a, start=1):
    cur = [i] + [0] * len(b)
    for j, y in enumerate(b, start=1):
      same = x == y and int(x) not in atomic
      cur[j] = min(prev[j] + 1, cur[j - 1] + 1, prev[j - 1] + (0 if same else 1))
    prev = cur
  return prev[-1]


def normalized_levenshtein(
  a: Sequence[int], b: Sequence[int], atomic_id: int | Iterable[int] | None = None
) -> float:
  """``levenshtein(a, b) / max(len(a), len(b))``, in [0, 1]; two empty sequences give 0."""
  longest = max(len(a), len(b))
  if longest == 0:
    return 0.0
  return levenshtein(a, b, atomic_id) / longest


def compositionality(
  sequences: Sequence[Sequence[int]], atomic_id: int | Iterable[int] | None = None
) -> float:
  """MAPLE's compositionality score ``f_comp``.

  ``1 - mean over unordered pairs (i < j) of levenshtein(s_i, s_j) / max(len s_i, len s_j)``,
  computed over the primitive-index sequences ("task sketches") of *successful* episodes only
  (filter before calling). 1 means every episode used the same sketch.

  Args:
    sequences: one list of primitive indices per successful episode.
    atomic_id: index (or indices) of the atomic primitive; such tokens never match, so a
      sketch made only of atomic calls shares no structure with any other.

  Returns:
    The score in [0, 1]. With fewer than two sequences there is no pair to compare and the
    score is defined as 1.0 (a single sketch is trivially consistent with itself).
  """
  seqs = [list(s) for s in sequences]
  if len(seqs) < 2:
    return 1.0
  dists = [normalized_levenshtein(a, b, atomic_id) for a, b in itertools.combinations(seqs, 2)]
  return float(1.0 - np.mean(dists))


def success_sketches(
  primitive_sequence: Any, success: Any, calls_to_success: Any | None = None
) -> list[list[int]]:
  """The task sketches of the successful episodes, each cut at the episode's first success.

  MAPLE truncates every primitive sequence at the first successful step before scoring
  compositionality (``samplers/rollout_functions.py``): calls an agent makes after success
  (e.g. atomic jitter while holding the cube up) are not part of its sketch. Rows of
  ``primitive_sequence`` are -1 padded; ``calls_to_success`` is the evaluator's count (None:
  whole episodes, for results recorded before it existed).
  """
  rows = np.asarray(primitive_sequence)
  ok = np.asarray(success) > 0.5
  cut = None if calls_to_success is None else np.asarray(calls_to_success)
  out = []
  for i, row in enumerate(rows):
    if not ok[i]:
      continue
    seq = [int(p) for p in row if p >= 0]
    if cut is not None and cut[i] > 0:
      seq = seq[: int(cut[i])]
    out.append(seq)
  return out


def failed_sketches(primitive_sequence: Any, success: Any, limit: int = 5) -> list[list[int]]:
  """The whole primitive sequences of the first `limit` failed episodes (-1 padding dropped):
  what a policy does when it does not succeed (a plateau, a primitive it repeats)."""
  rows = np.asarray(primitive_sequence)
  failed = np.flatnonzero(np.asarray(success) <= 0.5)[:limit]
  return [[int(p) for p in rows[i] if p >= 0] for i in failed]


# --- Learning curves ----------------------------------------------------------------------------


def smooth_curve(values: np.ndarray, window: int = 1) -> np.ndarray:
  """Centred moving average of odd ``window``; the window shrinks at the ends (no padding), so
  the first and last points are not pulled toward zero. NaNs are ignored within a window."""
  v = np.asarray(values, dtype=float)
  if window <= 1 or v.size == 0:
    return v.copy()
  half = window // 2
  valid = np.isfinite(v)
  csum = np.concatenate([[0.0], np.cumsum(np.where(valid, v, 0.0))])
  ccnt = np.concatenate([[0], np.cumsum(valid)])
  idx = np.arange(v.size)
  lo = np.clip(idx - half, 0, v.size)
  hi = np.clip(idx + half + 1, 0, v.size)
  cnt = ccnt[hi] - ccnt[lo]
  with np.errstate(invalid="ignore", divide="ignore"):
    return np.where(cnt > 0, (csum[hi] - csum[lo]) / np.maximum(cnt, 1), np.nan)


def normalize_curve(
  values: np.ndarray, lo: float | None = None, hi: float | None = None
) -> np.ndarray:
  """Affine map of ``values`` so ``lo -> 0`` and ``hi -> 1`` (defaults: the curve's nan-min and
  nan-max). A flat curve (``hi == lo``) maps to all zeros."""
  v = np.asarray(values, dtype=float)
  lo = float(np.nanmin(v)) if lo is None else float(lo)
  hi = float(np.nanmax(v)) if hi is None else float(hi)
  span = hi - lo
  if span == 0.0:
    return np.zeros_like(v)
  return (v - lo) / span


class Convergence(NamedTuple):
  """Result of :func:`convergence_time`. ``index`` is -1 and ``step`` NaN if never converged."""

  index: int
  step: float
  plateau: float


def reaches_target(value: float, target: float) -> bool:
  """``value >= target`` for success fractions, with a small tolerance for float rounding of
  fractions like 17/20; NaN never reaches."""
  return bool(np.isfinite(value) and value >= target - 1e-9)


def most_reached_first(stages: Mapping[str, float]) -> list[str]:
  """Stage names by the fraction of episodes that reached them, highest first: a task's order
  (logged and evaluated stages come sorted by name, wiped_90pct before wiped_half)."""
  return sorted(stages, key=lambda name: -stages[name])


CONFIRM_KEY = "eval/confirm_success"
# Confirmation evals draw their episodes from epoch keys far above any real epoch's, so they
# never repeat a curve eval's episodes.
_CONFIRM_KEY_OFFSET = 1 << 30


def success_stop(target: float | None, patience: int = 1) -> Callable[[Mapping], bool] | None:
  """The early-stop rule asked after each curve eval: True once ``patience`` evals in a row
  reach ``target`` (None: never stop). Where the eval carries a confirmation
  (`with_stop_confirmation`), that success decides instead of the curve eval's. The first eval
  of a few dozen episodes to reach a target is often a lucky draw: Lift IMP-HRL s1's 97 % curve
  eval (32 episodes) scored 86 % on 100 fresh ones (docs/results.md, session 12). A second eval
  in a row lowers that chance, but was not enough there (two 97 % evals, then 84 % on 100
  episodes): more episodes per eval are."""
  if target is None:
    return None
  if patience < 1:
    raise ValueError(f"stop patience must be at least 1 (got {patience})")
  streak = [0]

  def stop(metrics: Mapping) -> bool:
    success = metrics.get(CONFIRM_KEY, metrics["eval/episode_success"])
    streak[0] = streak[0] + 1 if reaches_target(success, target) else 0
    return streak[0] >= patience

  return stop


def with_stop_confirmation(
  eval_fn: Callable[[Any, int], dict[str, Any]], target: float | None, rounds: int
) -> Callable[[Any, int], dict[str, Any]]:
  """``eval_fn`` that, whenever its curve eval reaches ``target``, runs itself ``rounds`` more
  times on fresh episodes and logs their pooled success as ``eval/confirm_success`` (with
  ``eval/confirm_rounds``), which `success_stop` then reads. The stop so rests on episodes
  that were not selected for reaching the target: a 32-episode curve eval that reads >= 95 %
  is, one time in two or more, a policy at 85-90 % (Lift, session 12). Costs nothing until the
  target is reached, and compiles nothing new (the same program on other keys)."""
  if rounds < 0:
    raise ValueError(f"confirmation rounds must be at least 0 (got {rounds})")
  if target is None or rounds == 0:
    return eval_fn

  def confirmed_eval_fn(params: Any, epoch: int) -> dict[str, Any]:
    out = eval_fn(params, epoch)
    if not reaches_target(out["eval/episode_success"], target):
      return out
    extra = [eval_fn(params, _CONFIRM_KEY_OFFSET + epoch * rounds + j) for j in range(rounds)]
    # Every round has the same number of episodes: the pooled success is their mean.
    out[CONFIRM_KEY] = float(np.mean([e["eval/episode_success"] for e in extra]))
    out["eval/confirm_rounds"] = float(rounds)
    out["eval/epoch_eval_time"] += sum(float(e["eval/epoch_eval_time"]) for e in extra)
    return out

  return confirmed_eval_fn


def first_reaching(
  steps: Sequence[float], walltime: Sequence[float], values: Sequence[float], target: float
) -> tuple[float | None, float | None]:
  """(step, wall-clock) of the first curve point with ``value >= target``; (None, None) if none.

  Time-to-success: the first eval at which the success rate reaches the target
  (`reaches_target`).
  """
  for x, w, v in zip(steps, walltime, values, strict=True):
    if reaches_target(v, target):
      return float(x), float(w)
  return None, None


def convergence_time(
  steps: np.ndarray,
  values: np.ndarray,
  threshold_frac: float = 0.95,
  *,
  smooth: int = 1,
  plateau_frac: float = 0.1,
  target: float | None = None,
) -> Convergence:
  """When a learning curve becomes "near-optimal".

  Definition: smooth ``values`` (centred moving average of ``smooth`` points), take the final
  plateau ``P`` as the mean of the last ``plateau_frac`` of the smoothed points (or ``target``
  when the optimum is known, e.g. 1.0 for success rate), normalise the smoothed curve to [0, 1]
  with its minimum at 0 and ``P`` at 1, and return the first point from which the normalised
  curve stays ``>= threshold_frac`` until the end. A curve that never improves (``P`` equal to
  its minimum) counts as converged at its first point; a curve that never stays above the
  threshold (possible only with ``target``) gives ``index = -1, step = NaN``.

  ``steps`` is any increasing axis: environment steps, epochs or wall-clock seconds.
  """
  x = np.asarray(steps, dtype=float)
  y = smooth_curve(np.asarray(values, dtype=float), smooth)
  if x.shape != y.shape or x.ndim != 1 or x.size == 0:
    raise ValueError(f"steps and values must be equal-length 1-D arrays, got {x.shape}, {y.shape}")
  n_tail = max(1, int(round(plateau_frac * y.size)))
  plateau = float(np.nanmean(y[-n_tail:])) if target is None else float(target)
  lo = float(np.nanmin(y))
  if plateau <= lo:
    return Convergence(0, float(x[0]), plateau)
  ok = normalize_curve(y, lo, plateau) >= threshold_frac
  # "Stays": the suffix of points that are all above threshold; NaN points count as below.
  bad = np.flatnonzero(~ok)
  first = 0 if bad.size == 0 else int(bad[-1]) + 1
  if first >= y.size:
    return Convergence(-1, float("nan"), plateau)
  return Convergence(first, float(x[first]), plateau)


def mean_std_over_seeds(
  curves: Sequence[np.ndarray] | np.ndarray,
  steps: Sequence[np.ndarray] | None = None,
  grid: np.ndarray | None = None,
  ddof: int = 0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
  """Mean and standard deviation of several seeds' curves on a common x grid.

  Without ``steps`` the curves must have equal length and the grid is ``0..n-1``. With
  ``steps`` (one x array per curve, e.g. env steps or seconds that differ between seeds) each
  curve is linearly interpolated onto ``grid``; the default grid spans the overlap of all
  seeds' ranges with as many points as the longest curve, so no seed is extrapolated.
  NaNs are ignored per point (``nanmean``/``nanstd``).

  Returns:
    ``(grid, mean, std)``.
  """
  if steps is None:
    arr = np.asarray(curves, dtype=float)
    if arr.ndim != 2:
      raise ValueError("curves without steps must stack to (num_seeds, num_points)")
    xs = np.arange(arr.shape[1], dtype=float)
  else:
    if len(steps) != len(curves):
      raise ValueError(f"{len(curves)} curves but {len(steps)} step arrays")
    if grid is None:
      start = max(float(np.min(s)) for s in steps)
      stop = min(float(np.max(s)) for s in steps)
      if stop < start:
        raise ValueError("the seeds' step ranges do not overlap; pass grid")
      grid = np.linspace(start, stop, max(len(c) for c in curves))
    xs = np.asarray(grid, dtype=float)
    arr = np.stack(
      [
        np.interp(xs, np.asarray(s, float), np.asarray(c, float))
        for s, c in zip(steps, curves, strict=True)
      ]
    )
  # All-NaN columns warn ("Mean of empty slice"); NaN is the intended answer there.
  with warnings.catch_warnings():
    warnings.simplefilter("ignore", category=RuntimeWarning)
    return xs, np.nanmean(arr, axis=0), np.nanstd(arr, axis=0, ddof=ddof)


# --- Interaction force --------------------------------------------------------------------------


class ForceStats(NamedTuple):
  """Mean and standard deviation of max interaction force over successful episodes (N)."""

  mean: float
  std: float
  count: int


def max_force_stats(forces: np.ndarray, success: np.ndarray, ddof: int = 0) -> ForceStats:
  """Per-episode max contact force, summarised over *successful* episodes only (SPEC).

  Failed episodes are excluded because a policy that never touches anything would otherwise
  look gentlest. No successful episode gives ``ForceStats(nan, nan, 0)`` without warnings;
  NaN forces among the successes are ignored.
  """
  f = np.asarray(forces, dtype=float).reshape(-1)
  s = np.asarray(success).reshape(-1).astype(bool)
  if f.shape != s.shape:
    raise ValueError(f"forces {f.shape} and success {s.shape} must match")
  sel = f[s & np.isfinite(f)]
  if sel.size == 0:
    return ForceStats(float("nan"), float("nan"), 0)
  std = float(np.std(sel, ddof=ddof)) if sel.size > ddof else float("nan")
  return ForceStats(float(np.mean(sel)), std, int(sel.size))

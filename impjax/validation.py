"""Option checks shared by the typed configs and the CLI verbs: one place says what is allowed.

A config declares a `Kind` per field (``CHECKS = {"batch_size": POSITIVE_INT, ...}``) and calls
`check_fields` in ``__post_init__``; a verb calls `check_args` on its parsed flags before it
creates a folder or starts JAX. Both raise ``ValueError("NAME must be WHAT, got VALUE")``.

Values arrive from ``--env KEY=VALUE`` as JSON (a string when not JSON), so the checks are
strict about types: a string is never a number, a bool never a number (``True`` would pass as
1), a float never an int; an int is a fine float.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from collections.abc import Callable, Mapping, Sequence
from typing import Any

# The largest seed: PRNGKey wraps larger ones silently, and evals add 10_000.
MAX_SEED = 2**31 - 1


@dataclasses.dataclass(frozen=True)
class Kind:
  """A value check: ``ok(value)`` and the words for what is allowed (``describe``).

  ``tag`` names the family ("positive_int", "probability", ...) for tests that draw bad values.
  """

  tag: str
  describe: str
  ok: Callable[[Any], bool]

  def check(self, name: str, value: Any) -> None:
    if not self.ok(value):
      raise ValueError(f"{name} must be {self.describe}, got {_show(value)}")


def _show(value: Any) -> str:
  # 'abc' (quoted) reads as "you gave a string"; numbers as typed; tuples as the JSON lists
  # the user typed.
  if isinstance(value, (tuple, list)):
    return "[" + ", ".join(_show(x) for x in value) + "]"
  return repr(value)


def is_int(v: Any) -> bool:
  return isinstance(v, numbers.Integral) and not isinstance(v, bool)


def is_number(v: Any) -> bool:
  return isinstance(v, numbers.Real) and not isinstance(v, bool)


def is_finite(v: Any) -> bool:
  return is_number(v) and math.isfinite(v)


def _seq(v: Any) -> bool:
  return isinstance(v, Sequence) and not isinstance(v, (str, bytes))


INT = Kind("int", "an integer", is_int)
POSITIVE_INT = Kind("positive_int", "a positive integer", lambda v: is_int(v) and v > 0)
NON_NEGATIVE_INT = Kind("non_negative_int", "an integer >= 0", lambda v: is_int(v) and v >= 0)
SEED = Kind("seed", f"an integer in [0, {MAX_SEED}]", lambda v: is_int(v) and 0 <= v <= MAX_SEED)
FINITE = Kind("finite", "a finite number", is_finite)
POSITIVE = Kind("positive", "a positive finite number", lambda v: is_finite(v) and v > 0)
NON_NEGATIVE = Kind("non_negative", "a finite number >= 0", lambda v: is_finite(v) and v >= 0)
PROBABILITY = Kind("probability", "a number in [0, 1]", lambda v: is_finite(v) and 0 <= v <= 1)
# Discount and Polyak rate: 0 would learn nothing, 1 is allowed (no discounting / hard copy).
UNIT_OPEN_CLOSED = Kind(
  "unit_open_closed", "a number in (0, 1]", lambda v: is_finite(v) and 0 < v <= 1
)
BOOL = Kind("bool", "true or false", lambda v: isinstance(v, bool))
STRING = Kind("string", "a string", lambda v: isinstance(v, str))


def optional(kind: Kind) -> Kind:
  """``kind`` or None (JSON null)."""
  return Kind(f"optional_{kind.tag}", f"{kind.describe} or null", lambda v: v is None or kind.ok(v))


def one_of(*choices: str) -> Kind:
  return Kind("choice", "one of " + ", ".join(map(repr, choices)), lambda v: v in choices)


def sequence_of(kind: Kind, length: int | None = None, non_empty: bool = False) -> Kind:
  """A list/tuple of ``kind`` values (JSON gives lists, Python code tuples: both are fine)."""
  size = f"{length} values" if length is not None else "values"
  what = f"a {'non-empty ' if non_empty else ''}list of {size}, each {kind.describe}"

  def ok(v: Any) -> bool:
    if not _seq(v) or (length is not None and len(v) != length) or (non_empty and not v):
      return False
    return all(kind.ok(x) for x in v)

  return Kind("sequence", what, ok)


def ordered_pair(kind: Kind = FINITE, strict: bool = False) -> Kind:
  """``[lo, hi]`` with ``lo <= hi`` (``lo < hi`` if ``strict``): a range."""
  rel = "<" if strict else "<="

  def ok(v: Any) -> bool:
    if not (_seq(v) and len(v) == 2 and all(kind.ok(x) for x in v)):
      return False
    return v[0] < v[1] if strict else v[0] <= v[1]

  return Kind("pair", f"a pair [lo, hi] with lo {rel} hi, each {kind.describe}", ok)


def box(dim: int) -> Kind:
  """``[[lo...], [hi...]]``: two finite ``dim``-vectors with ``lo <= hi`` per axis."""

  def ok(v: Any) -> bool:
    if not (_seq(v) and len(v) == 2 and all(_seq(b) and len(b) == dim for b in v)):
      return False
    lo, hi = v
    finite = all(is_finite(x) for x in (*lo, *hi))
    return finite and all(a <= b for a, b in zip(lo, hi, strict=True))

  return Kind("box", f"a pair [low, high] of {dim} finite numbers each, low <= high per axis", ok)


def instance(cls: type) -> Kind:
  return Kind("instance", f"a {cls.__name__}", lambda v: isinstance(v, cls))


def frozen(value: Any) -> Any:
  """Lists as tuples, nested: config.json and the command line give lists back, while the
  frozen configs want tuples (to compare and hash alike whichever way a setting came)."""
  return tuple(frozen(v) for v in value) if isinstance(value, list | tuple) else value


def check_fields(obj: Any, checks: Mapping[str, Kind]) -> None:
  """Checks each field of dataclass ``obj`` named in ``checks``; the first bad one raises."""
  for name, kind in checks.items():
    kind.check(name, getattr(obj, name))


def unchecked_fields(cls: type, checks: Mapping[str, Kind]) -> tuple[list[str], list[str]]:
  """(fields of ``cls`` without a check, checks naming no field): both should be empty."""
  names = [f.name for f in dataclasses.fields(cls)]
  return [n for n in names if n not in checks], [n for n in checks if n not in names]


def flag(dest: str) -> str:
  """The flag of an argparse destination: ``num_envs`` -> ``--num-envs``."""
  return "--" + dest.replace("_", "-")


def check_args(args: Any, checks: Mapping[str, Kind], skip_none: Sequence[str] = ()) -> None:
  """Checks parsed flags (an argparse Namespace); ``skip_none``: flags whose None means unset."""
  for dest, kind in checks.items():
    value = getattr(args, dest)
    if value is None and dest in skip_none:
      continue
    kind.check(flag(dest), value)


def check_divisible(values: Mapping[str, int], device_count: int) -> None:
  """Sizes split over devices must split evenly."""
  for name, value in values.items():
    if value % device_count:
      raise ValueError(
        f"{name}={value} is not divisible by the device count {device_count}; "
        f"use a multiple of {device_count}"
      )

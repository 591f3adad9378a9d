"""Argument parsing shared by the CLI verbs (train, sweep, reproduce, bench)."""

from __future__ import annotations

import argparse
import json
from collections.abc import Callable, Iterable

from impjax.validation import frozen


def as_flag(dest: str) -> str:
  """An argparse dest as its command-line flag: ``num_envs`` -> ``--num-envs``."""
  return "--" + dest.replace("_", "-")


def given_options(
  args: argparse.Namespace,
  add_arguments: Callable[[argparse.ArgumentParser], None],
  names: Iterable[str],
) -> list[str]:
  """Which of the options `names` (dests) `args` holds away from their defaults in the parser
  `add_arguments` builds, in the order of `names` (names the parser does not define are
  skipped): the options a mode would otherwise ignore silently."""
  parser = argparse.ArgumentParser()
  add_arguments(parser)
  defaults = vars(parser.parse_args([]))
  return [k for k in names if k in defaults and getattr(args, k) != defaults[k]]


def parse_overrides(items: list[str], what: str) -> dict:
  """`KEY=VALUE` strings -> a dict; values are JSON where they parse (lists become tuples, as
  the frozen configs want), else strings. `what` names the overrides in the error message."""
  out = {}
  for item in items:
    if "=" not in item:
      raise ValueError(f"{what} override {item!r} is not KEY=VALUE")
    key, value = item.split("=", 1)
    try:
      out[key] = json.loads(value)
    except json.JSONDecodeError:
      out[key] = value
    out[key] = frozen(out[key])
  return out

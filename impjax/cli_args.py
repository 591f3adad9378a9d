"""Argument parsing shared by the CLI verbs (train, sweep, reproduce, bench)."""

from __future__ import annotations

import json

from impjax.validation import frozen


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

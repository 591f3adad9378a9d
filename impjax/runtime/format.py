"""The export format: ``DIR/policy.npz`` (weights) + ``DIR/meta.json`` (everything else).

Kept in the runtime package (stdlib and numpy only) so the writer (``impjax.export``) and the
reader agree on names and the version without the reader importing JAX. See docs/deploy.md.

``policy.npz``: float32 arrays named ``<head>/<name>``: ``task/kernel_i [1, in, out]``,
``task/bias_i [1, out]`` (the primitive head, K logits), ``param/kernel_i [K, in, out]``,
``param/bias_i [K, out]`` (K parameter heads, each giving P means then P log-stds).
"""

from __future__ import annotations

import json
import os
from typing import Any

import numpy as np

FORMAT_VERSION = 1
META = "meta.json"
WEIGHTS = "policy.npz"


class ExportFormatError(ValueError):
  """An export folder that is missing, damaged or of a format this runtime does not read."""


def read_meta(folder: str) -> dict[str, Any]:
  path = os.path.join(folder, META)
  if not os.path.exists(path):
    raise ExportFormatError(f"{folder} is not a policy export (no {META}); run impjax export")
  try:
    with open(path) as f:
      meta = json.load(f)
  except (OSError, ValueError) as e:
    raise ExportFormatError(f"{path} is not valid JSON ({e})") from None
  version = meta.get("format_version") if isinstance(meta, dict) else None
  if version != FORMAT_VERSION:
    raise ExportFormatError(
      f"{path}: format_version {version!r}; this runtime reads version {FORMAT_VERSION}"
    )
  return meta


def read_weights(folder: str) -> dict[str, np.ndarray]:
  path = os.path.join(folder, WEIGHTS)
  if not os.path.exists(path):
    raise ExportFormatError(f"{folder} has no {WEIGHTS}")
  with np.load(path, allow_pickle=False) as z:
    return {k: np.asarray(z[k]) for k in z.files}


def write(folder: str, meta: dict[str, Any], weights: dict[str, np.ndarray]) -> None:
  """Writes both files (weights first: a folder with a meta.json is complete)."""
  os.makedirs(folder, exist_ok=True)
  np.savez(
    os.path.join(folder, WEIGHTS), **{k: np.asarray(v, np.float32) for k, v in weights.items()}
  )
  tmp = os.path.join(folder, META + ".tmp")
  with open(tmp, "w") as f:
    json.dump({"format_version": FORMAT_VERSION, **meta}, f, indent=2)
  os.replace(tmp, os.path.join(folder, META))

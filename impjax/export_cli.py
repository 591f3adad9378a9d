"""``impjax export RUN --out DIR [--best]``: a trained policy for the numpy runtime.

Writes ``DIR/policy.npz`` and ``DIR/meta.json`` (docs/deploy.md); ``impjax.runtime.Runtime``
loads them without JAX or MuJoCo.
"""

from __future__ import annotations

import argparse
import os
import sys


def add_arguments(p: argparse.ArgumentParser) -> None:
  p.add_argument("run_dir", help="a run folder made by impjax train")
  p.add_argument("--out", required=True, help="the folder to write (created if missing)")
  p.add_argument(
    "--best", action="store_true", help="the parameters of the run's best eval, not the latest"
  )


def run(args: argparse.Namespace) -> int:
  from impjax import checkpoint, export
  from impjax.runtime import FORMAT_VERSION

  kind = "best" if args.best else "params"
  try:  # before any env is built or JAX starts
    cfg, _ = checkpoint.check_run(args.run_dir, kind)
    if cfg["task"] not in export.SUPPORTED_TASKS:
      raise ValueError(
        f"{args.run_dir} is a {cfg['task']!r} run; the runtime supports "
        f"{', '.join(export.SUPPORTED_TASKS)}"
      )
    if os.path.exists(args.out) and not os.path.isdir(args.out):
      raise ValueError(f"--out {args.out} is a file, not a folder")
    meta = export.export_run(args.run_dir, args.out, kind)
  except (FileNotFoundError, ValueError) as e:
    print(f"impjax export: error: {e}", file=sys.stderr)
    return 2
  src = meta["source"]
  print(
    f"exported {args.run_dir} ({meta['task']}, {meta['method']}, {kind} of epoch "
    f"{src['params_epoch']}) to {args.out}: policy.npz + meta.json (format "
    f"{FORMAT_VERSION})"
  )
  return 0

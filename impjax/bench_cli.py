"""``impjax bench``: the verb's entry point. One process runs :mod:`impjax.bench`;
``--jobs N`` (N > 1) runs it in worker processes (:mod:`impjax.bench_jobs`, which drives
``impjax.bench``). Dispatching here, above both, keeps the import arrows one way.

    python -m impjax.bench_cli --all --jobs 4
"""

from __future__ import annotations

import argparse
import sys

from impjax import bench, bench_learner
from impjax.bench import RUN_CHECKS  # noqa: F401  (the verb's flags)


def add_arguments(parser: argparse.ArgumentParser) -> None:
  """The physics bench's flags and --learner's (bench_learner builds on bench: both from here)."""
  bench.add_arguments(parser)
  bench_learner.add_arguments(parser)


def run(args: argparse.Namespace) -> int:
  if getattr(args, "learner", False):  # bench_learner builds on bench: dispatch from above both
    bench.check_args(args)
    return bench_learner.run(args)
  if args.jobs > 1:  # before anything starts JAX: the workers own the device
    bench.check_args(args)
    bench.TIMING_LOCK = args.timing_lock
    from impjax import bench_jobs

    return bench_jobs.run(args)
  return bench.run(args)


def main(argv: list[str] | None = None) -> int:
  parser = argparse.ArgumentParser(prog="impjax bench", description=bench.__doc__.splitlines()[0])
  add_arguments(parser)
  return run(parser.parse_args(argv))


if __name__ == "__main__":
  sys.exit(main())

"""The ``impjax`` command line: ``impjax <verb> --help``.

Each verb lives in its own module exposing ``add_arguments(parser)`` and ``run(args) -> int``;
modules are imported lazily so ``impjax --help`` is instant and JAX starts only when needed.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from typing import NoReturn

from impjax import _xla_flags  # noqa: F401  (before any JAX import)

VERBS: dict[str, tuple[str, str]] = {
  "train": ("impjax.train_cli", "train a policy (IMP-HRL, MAPLE or an ablation)"),
  "eval": ("impjax.eval_cli", "evaluate a trained run"),
  "export": ("impjax.export_cli", "export a trained policy for the numpy robot runtime"),
  "bench": ("impjax.bench_cli", "measure physics/control/primitive throughput"),
  "render": ("impjax.render", "render a rollout to MP4 or PNG"),
  "fit-gains": ("impjax.gains_cli", "fit adaptive-controller beta/gamma from demonstrations"),
  "sweep": ("impjax.sweep", "train a beta/gamma grid at once"),
  "reproduce": ("impjax.reproduce", "reproduce the paper's tables and figures"),
}


class ArgumentParser(argparse.ArgumentParser):
  """Bad flags get one line on stderr (exit 2), not the usage block: the error is the news."""

  def error(self, message: str) -> NoReturn:
    self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> tuple[argparse.ArgumentParser, dict[str, object]]:
  parser = ArgumentParser(prog="impjax", description=__doc__.splitlines()[0])
  sub = parser.add_subparsers(dest="verb", metavar="VERB")
  modules: dict[str, object] = {}
  requested = sys.argv[1] if len(sys.argv) > 1 else None
  for verb, (module_name, help_text) in VERBS.items():
    p = sub.add_parser(verb, help=help_text, description=help_text)
    # Import only the requested verb's module (its arguments are needed for --help too).
    if verb == requested:
      try:
        module = importlib.import_module(module_name)
      except ModuleNotFoundError as e:
        if e.name != module_name:
          raise
        module = None
      if module is not None:
        module.add_arguments(p)
        modules[verb] = module
  return parser, modules


def main(argv: list[str] | None = None) -> int:
  if argv is not None:
    sys.argv = [sys.argv[0], *argv]
  parser, modules = build_parser()
  args = parser.parse_args(sys.argv[1:])
  if args.verb is None:
    parser.print_help()
    return 2
  module = modules.get(args.verb)
  if module is None:
    print(f"impjax {args.verb}: not available in this version.", file=sys.stderr)
    return 2
  try:
    return int(module.run(args) or 0)
  except SystemExit as e:
    # Verbs stop on bad input with SystemExit("impjax VERB: ..."): one line, and the usage
    # error's exit status, not 1.
    if isinstance(e.code, str):
      print(e.code, file=sys.stderr)
      return 2
    raise


if __name__ == "__main__":
  sys.exit(main())

"""The paper reproduction as a script: ``python -m experiments.reproduce ARGS`` is
``impjax reproduce ARGS`` (the library code is :mod:`impjax.reproduce`).
"""

from __future__ import annotations

import sys

from impjax import _xla_flags  # noqa: F401  (sets XLA_FLAGS before JAX starts a backend)
from impjax.reproduce import *  # noqa: F403  (the old names, for scripts that import them here)

if __name__ == "__main__":
  from impjax.cli import main

  sys.exit(main(["reproduce", *sys.argv[1:]]))

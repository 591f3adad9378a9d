"""Lift IMP-HRL at discount 0.95 against today's `cpu` preset (0.99).

Variant (folders here): ``g095``, `--sac discount=0.95`, otherwise the `cpu` preset, 32 envs, no
stop rule. ``python compare.py`` (from the repository root or here; matplotlib) runs
`experiments.compare_variants` on this folder: a table over the env steps both runs of a pair
reached, compare.png and compare.json.
"""

import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.abspath(os.path.join(HERE, "..", "..", "..", "..")))
from experiments.compare_variants import main  # noqa: E402

if __name__ == "__main__":
  main(["--dir", HERE, "--variant", "g095=discount 0.95", "--baseline", "discount 0.99"])

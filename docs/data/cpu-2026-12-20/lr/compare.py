"""Lift IMP-HRL with slower Adam steps against today's `cpu` preset (3e-4 everywhere).

Variants (folders here): ``lr1e-4``, 1e-4 for the policy, critics and temperatures;
``pi1e-4``, 1e-4 for the policy and temperatures, the critics at 3e-4.
``python compare.py`` (from the repository root or here; matplotlib) runs
`experiments.compare_variants` on this folder: a table over the env steps both runs of a pair
reached, compare.png and compare.json.
"""

import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.abspath(os.path.join(HERE, "..", "..", "..", "..")))
from experiments.compare_variants import main  # noqa: E402

if __name__ == "__main__":
  main(
    ["--dir", HERE, "--variant", "lr1e-4=Adam 1e-4"]
    + ["--variant", "pi1e-4=Adam 1e-4 policy/alpha, 3e-4 critics"]
  )

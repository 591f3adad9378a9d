"""Lift: a scripted grasp, then one reach straight up to table + z, for several z.

Run from the root of a checkout at or after the Lift keypoint commit, which added
`_grasp_then_reach` to tests/test_primitives.py (before it: apply keypoint.diff), with
PYTHONPATH=. (output: reach_height_probe.txt).
"""

import sys

import jax
import numpy as np

import envs_mjx

sys.path.insert(0, "tests")
import test_primitives as T  # noqa: E402

env = envs_mjx.make("lift")
lift = (env, jax.jit(jax.vmap(env.reset)), jax.jit(jax.vmap(env.step)))
for z in (0.10, 0.20, 0.22, 0.24, 0.28):
  succ, lifted = T._grasp_then_reach(lift, lambda table_z, z=z: table_z + z)
  print(
    f"reach to table + {z:.2f}: success {np.mean(succ):.2f}, "
    f"cube centre - table {np.mean(lifted):.3f}",
    flush=True,
  )

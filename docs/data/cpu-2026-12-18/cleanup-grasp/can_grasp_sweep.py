"""Scripted Cleanup can grasps at a range of heights: ``python can_grasp_sweep.py [N] [XY_ERR_M]``.

The scripted solution's can grasp (the can's xy and yaw, plus a random xy error of XY_ERR_M in a
random direction) with the goal DZ above the can's centre, then its reach above the box and the
open. Prints, per DZ, where the EE site ended above the can's centre, the fingertips' lowest
point above the table, how often the can was held after the grasp and after the reach, and how
often it ended in the box. Same stiffness as the scripted solution (300, 300, 300, 150). The
grasp goal is clipped to the task's grasp range (MAPLE's z 0.80-0.85 m, table frame), so DZ
outside -2.5..+2.5 cm is clipped.
"""

import sys

import jax
import numpy as np

import envs_mjx
from impjax.scripted import Call, _np, cleanup_script, ee_pos, run_script

n = int(sys.argv[1]) if len(sys.argv) > 1 else 32
xy_err = float(sys.argv[2]) if len(sys.argv) > 2 else 0.0
env = envs_mjx.make("cleanup", method="imp-hrl")
reset = jax.jit(jax.vmap(env.reset))
step = jax.jit(jax.vmap(env.step))
grasp_call, bin_call, open_call = cleanup_script(env)[:3]
rng = np.random.default_rng(0)
bounds = env.config.primitives.grasp_push_xyz_bounds
print(f"{n} envs, xy error {100 * xy_err:.1f} cm, grasp range {bounds}")
for dz in (-0.025, -0.015, -0.01, -0.005, 0.0, 0.005, 0.01, 0.015, 0.02, 0.025):
  states = reset(jax.random.split(jax.random.PRNGKey(1), n))
  ang = rng.uniform(0, 2 * np.pi, n)
  off = np.stack([np.cos(ang), np.sin(ang), np.zeros(n), np.zeros(n)], -1) * xy_err

  def grasp_at(e, s, dz=dz, off=off):
    p = grasp_call.params(e, s) + off
    p[:, 2] += dz
    return p

  states = run_script(env, states, [Call("grasp", grasp_at, grasp_call.stiffness)], step)
  can = _np(states.data.xpos[:, env._can_body])
  site_dz = ee_pos(env, states)[:, 2] - can[:, 2]
  held = _np(jax.vmap(env.grasped)(states.data))
  states = run_script(env, states, [bin_call], step)
  held2 = _np(jax.vmap(env.grasped)(states.data))
  states = run_script(env, states, [open_call], step)
  in_bin = _np(jax.vmap(env.in_bin)(states.data, states.info))
  print(
    f"goal dz {100 * dz:+5.1f} cm: EE site ended {100 * site_dz.mean():+.1f} +- "
    f"{100 * site_dz.std():.1f} cm above the can centre, held after grasp {held.mean():.2f}, "
    f"after the reach {held2.mean():.2f}, in the box {in_bin.mean():.2f}"
  )

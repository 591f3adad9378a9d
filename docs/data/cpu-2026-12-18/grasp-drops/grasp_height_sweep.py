"""Scripted Lift grasps at a range of heights: ``python grasp_height_sweep.py [N] [XY_ERR_M]``.

A grasp aimed at the cube (its yaw, xy plus a random error of XY_ERR_M in a random direction)
with the goal DZ above the cube's centre, then two reaches straight up to 1.08 m (the scripted
solution's lift, table frame). Prints, per DZ, where the EE site ended above the cube's centre,
how often the cube was held after the grasp, and the episode success. Same stiffness as the
scripted solution (300, 300, 300, 150)."""

import sys

import jax
import numpy as np

import envs_mjx
from impjax.scripted import Call, _np, ee_pos, lift_script, run_script

n = int(sys.argv[1]) if len(sys.argv) > 1 else 32
xy_err = float(sys.argv[2]) if len(sys.argv) > 2 else 0.0
env = envs_mjx.make("lift", method="imp-hrl")
reset = jax.jit(jax.vmap(env.reset))
step = jax.jit(jax.vmap(env.step))
grasp_call, up_call, _ = lift_script(env)
rng = np.random.default_rng(0)
print(f"{n} envs, xy error {100 * xy_err:.1f} cm")
for dz in (-0.02, -0.01, 0.0, 0.01, 0.015, 0.02, 0.025, 0.03):
  states = reset(jax.random.split(jax.random.PRNGKey(1), n))
  ang = rng.uniform(0, 2 * np.pi, n)
  off = np.stack([np.cos(ang), np.sin(ang), np.zeros(n), np.zeros(n)], -1) * xy_err

  def grasp_at(e, s, dz=dz, off=off):
    p = grasp_call.params(e, s) + off
    p[:, 2] += dz
    return p

  states = run_script(env, states, [Call("grasp", grasp_at, grasp_call.stiffness)], step)
  cube = _np(states.data.xpos[:, env._cube_body])
  site_dz = ee_pos(env, states)[:, 2] - cube[:, 2]
  held = _np(jax.vmap(env.grasped)(states.data))
  states = run_script(env, states, [up_call, up_call], step)
  succ = _np(states.metrics["success"])
  print(
    f"goal dz {100 * dz:+5.1f} cm: EE site ended {100 * site_dz.mean():+.1f} +- "
    f"{100 * site_dz.std():.1f} cm, held {held.mean():.2f}, success {succ.mean():.2f}"
  )

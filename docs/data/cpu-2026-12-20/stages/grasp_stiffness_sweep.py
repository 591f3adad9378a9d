"""Scripted Lift grasps at a range of stiffnesses: ``python grasp_stiffness_sweep.py [N]``.

A grasp aimed at the cube (its yaw; its xy plus an error of XY_ERR m in a random direction;
0.8 cm below its centre, where the learnt IMP-HRL s2 policy aims, `s2-grasp_goals.txt`) with
the initial stiffness K on x, y, z (yaw 150), then the scripted solution's two reaches straight
up (stiffness 300, 300, 300, 150). Prints, per (K, error), where the EE site ended against the
cube's centre, how often the cube was held after the grasp and the episode success. The
learnt s2 grasps start at Kz 39 +- 24 1/s^2."""

import sys

import jax
import numpy as np

import envs_mjx
from impjax.scripted import Call, _np, ee_pos, lift_script, run_script

n = int(sys.argv[1]) if len(sys.argv) > 1 else 32
env = envs_mjx.make("lift", method="imp-hrl")
reset = jax.jit(jax.vmap(env.reset))
step = jax.jit(jax.vmap(env.step))
grasp_call, up_call, _ = lift_script(env)
rng = np.random.default_rng(0)
print(f"{n} envs per row; grasp goal 0.8 cm below the cube's centre")
for xy_err in (0.0, 0.01, 0.02, 0.025, 0.03):
  for k in (20.0, 40.0, 80.0, 150.0, 300.0):
    states = reset(jax.random.split(jax.random.PRNGKey(1), n))
    ang = rng.uniform(0, 2 * np.pi, n)
    off = np.stack([np.cos(ang), np.sin(ang), np.zeros(n), np.zeros(n)], -1) * xy_err

    def grasp_at(e, s, off=off):
      p = grasp_call.params(e, s) + off
      p[:, 2] -= 0.008
      return p

    states = run_script(env, states, [Call("grasp", grasp_at, (k, k, k, 150.0))], step)
    cube = _np(states.data.xpos[:, env._cube_body])
    d = ee_pos(env, states) - cube
    held = _np(jax.vmap(env.grasped)(states.data))
    states = run_script(env, states, [up_call, up_call], step)
    succ = _np(states.metrics["success"])
    off_xy = 100 * np.linalg.norm(d[:, :2], axis=1).mean()
    print(
      f"xy error {100 * xy_err:.1f} cm, K {k:5.0f}: EE site ended xy {off_xy:.1f}"
      f" cm, z {100 * d[:, 2].mean():+.1f} cm from the cube centre; held {held.mean():.2f}, "
      f"success {succ.mean():.2f}",
      flush=True,
    )

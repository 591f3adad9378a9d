"""Off-centre scripted Lift grasps, with MAPLE's 3 closed-gripper steps and with more:
``python grasp_settle_sweep.py [N]``.

As grasp_stiffness_sweep.py at the learnt policy's grasp stiffness (K 40 on x, y, z; yaw 150)
and xy errors of 2-3.5 cm (the learnt drops: EE site 1.7-2.6 cm off the cube's centre), with
the grasp's `num_grasp_steps` 3 (MAPLE's, the default) and 6. Prints the finger opening at the
grasp's end, whether the cube was held then, and the success after the scripted lift."""

import sys

import jax
import numpy as np

import envs_mjx
from impjax.scripted import Call, _np, ee_pos, lift_script, run_script

n = int(sys.argv[1]) if len(sys.argv) > 1 else 32
for steps in (3, 6):
  env = envs_mjx.make("lift", method="imp-hrl", num_grasp_steps=steps)
  reset = jax.jit(jax.vmap(env.reset))
  step = jax.jit(jax.vmap(env.step))
  grasp_call, up_call, _ = lift_script(env)
  rng = np.random.default_rng(0)
  for xy_err in (0.02, 0.025, 0.03, 0.035):
    states = reset(jax.random.split(jax.random.PRNGKey(1), n))
    ang = rng.uniform(0, 2 * np.pi, n)
    off = np.stack([np.cos(ang), np.sin(ang), np.zeros(n), np.zeros(n)], -1) * xy_err

    def grasp_at(e, s, off=off, aim=grasp_call.params):
      p = aim(e, s) + off
      p[:, 2] -= 0.008
      return p

    states = run_script(env, states, [Call("grasp", grasp_at, (40.0, 40.0, 40.0, 150.0))], step)
    d = ee_pos(env, states) - _np(states.data.xpos[:, env._cube_body])
    held = _np(jax.vmap(env.grasped)(states.data))
    width = _np(jax.vmap(env.gripper_opening)(states.data))
    states = run_script(env, states, [up_call, up_call], step)
    succ = _np(states.metrics["success"])
    print(
      f"num_grasp_steps {steps}, xy error {100 * xy_err:.1f} cm: EE site "
      f"{100 * np.linalg.norm(d[:, :2], axis=1).mean():.1f} cm off the centre, opening "
      f"{width.mean():.2f}, held {held.mean():.2f}, success {succ.mean():.2f}",
      flush=True,
    )

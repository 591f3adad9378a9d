"""Per-control-step trace of a Lift policy: ``python trace.py RUN N SEED OUT.npz``.

Runs the deterministic policy on N episodes with the evaluator's key layout (seed 12345 gives
``impjax eval``'s episodes), saves every step's primitive, parameters, EE/cube position, grasp
flag and finger opening, and prints the calls of the first failed episodes.
"""

import sys

import jax
import numpy as np

from impjax import checkpoint
from impjax.agents import networks as networks_lib
from impjax.agents.acting import batched

run, n, seed, out_path = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), sys.argv[4]
env, networks, params, step, cfg = checkpoint.load_params(run)
policy = networks_lib.make_inference_fn(networks)
k = env.num_primitives
T = env.episode_control_steps


@jax.jit
def roll(pp, key):
  key_reset, key_roll = jax.random.split(key)
  s = batched(env, "reset")(jax.random.split(key_reset, n))

  def body(s, step_key):
    a = policy(pp, s.obs, step_key, True)
    needs = s.info["needs_action"].astype(bool)
    ns = batched(env, "control_step")(s, a)
    d = ns.data
    out = dict(
      needs=needs,
      a=a,
      done=ns.info["primitive_done"],
      epdone=ns.done,
      grasped=jax.vmap(env.grasped)(d),
      cube=jax.vmap(env.cube_pos)(d),
      ee=jax.vmap(lambda x: env.ee_pose(x)[0])(d),
      width=jax.vmap(env.gripper_opening)(d),
      succ=ns.metrics["success"],
      rew=ns.reward,
      tz=ns.info["table_z"],
    )
    return ns, out

  _, trace = jax.lax.scan(body, s, jax.random.split(key_roll, T))
  return trace


tr = jax.device_get(roll(params.policy, jax.random.PRNGKey(seed)))
succ_any = np.zeros(n, bool)
ended = np.zeros(n, bool)
for t in range(T):
  succ_any |= (tr["succ"][t] > 0.5) & ~ended
  ended |= tr["epdone"][t] > 0.5
print("success", succ_any.mean(), "params epoch", step)
np.savez(out_path, **{key: np.asarray(v) for key, v in tr.items()}, succ_any=succ_any)
for e in np.where(~succ_any)[0][:8]:
  print(f"--- env {e}  cube0 {tr['cube'][0, e].round(3)} table_z {tr['tz'][0, e]:.3f}")
  start, calls = None, 0
  for t in range(T):
    if tr["needs"][t, e]:
      start, act = t, tr["a"][t, e]
    if tr["done"][t, e] and start is not None:
      calls += 1
      if calls > 14:
        break
      name = env.primitive_names[int(np.argmax(act[:k]))]
      print(
        f"{name:7s} t{start:3d}-{t:3d} par {np.round(act[k : k + 4], 2)} "
        f"ee {tr['ee'][t, e].round(3)} cube {tr['cube'][t, e].round(3)} "
        f"grasp {int(tr['grasped'][t, e])} w {tr['width'][t, e]:.3f} r {tr['rew'][t, e]:.2f}"
      )
    if tr["epdone"][t, e]:
      break

"""Where a policy's max interaction force comes from: ``python force_trace.py RUN N SEED OUT.npz``.

Runs the deterministic policy on N episodes with the evaluator's key layout (seed 12345 gives
``impjax eval``'s episodes) and saves, per control step: the primitive, the running per-call
max force (``info['prim_max_force']``, substep maximum), the stiffness in use, the setpoint and
EE position. ``ENV_OVERRIDES='{"k_max": 150}'`` runs the same policy in an env with other
settings. Prints, over the successful episodes, which primitive made each episode's max
force, the stiffness at call start and at that step, and the setpoint-EE error there.
"""

import collections
import json
import os
import sys
import warnings

import jax
import jax.numpy as jnp
import numpy as np

import envs_mjx
from impjax import checkpoint
from impjax.agents import networks as networks_lib
from impjax.agents.acting import batched

run, n, seed, out_path = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), sys.argv[4]
env, networks, params, step, cfg = checkpoint.load_params(run)
if os.environ.get("ENV_OVERRIDES"):  # e.g. '{"k_max": 150}': the same policy, another env
  extra = json.loads(os.environ["ENV_OVERRIDES"])
  env = envs_mjx.make(
    cfg["task"], method=cfg["method"], **checkpoint.recorded_env_overrides(cfg), **extra
  )
  print("env overrides:", extra)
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
    ee = jax.vmap(lambda x: env.ee_pose(x)[0])(ns.data)
    out = dict(
      needs=needs,
      prim=jnp.argmax(a[:, :k], axis=-1),
      pfmax=ns.info["prim_max_force"],
      stiff=ns.info["stiffness"],
      err=jnp.linalg.norm(ns.info["setpoint"] - ee, axis=-1),
      epdone=ns.done,
      succ=ns.metrics["success"],
      fmax=ns.metrics["max_contact_force"],
    )
    return ns, out

  _, trace = jax.lax.scan(body, s, jax.random.split(key_roll, T))
  return trace


tr = {
  key: np.asarray(v)
  for key, v in jax.device_get(roll(params.policy, jax.random.PRNGKey(seed))).items()
}
np.savez(out_path, **tr)
names = env.primitive_names
by_prim = collections.defaultdict(list)
n_succ = 0
for e in range(n):
  ended = np.cumsum(tr["epdone"][:, e] > 0.5) - (tr["epdone"][:, e] > 0.5)
  live = ended == 0
  first = (
    np.argmax((tr["succ"][:, e] > 0.5) & live) if np.any((tr["succ"][:, e] > 0.5) & live) else None
  )
  if first is None:
    continue
  n_succ += 1
  last = np.max(np.where(live)[0])
  fm = tr["fmax"][last, e]
  if fm <= 0:
    by_prim["(no contact)"].append((0.0, np.nan, np.nan, np.nan))
    continue
  t_star = int(np.argmax(tr["fmax"][:, e] >= fm - 1e-6))
  t0 = max(t for t in range(t_star + 1) if tr["needs"][t, e])
  k_start = tr["stiff"][t0, e, :3]  # after the first step of the call (the latch step)
  by_prim[names[int(tr["prim"][t0, e])]].append(
    (fm, k_start.mean(), tr["stiff"][t_star, e, :3].mean(), tr["err"][t_star, e])
  )
print(f"{run}: params epoch {step}, {n_succ}/{n} successes")
print(
  "primitive making the episode max | n | force (N) | K_xyz mean after latch | at the max | "
  "|setpoint-EE| (cm)"
)
warnings.simplefilter("ignore", RuntimeWarning)  # nanmean of the no-contact rows
for name, rows in sorted(by_prim.items(), key=lambda kv: -len(kv[1])):
  r = np.array(rows)
  print(
    f"{name:14s} | {len(r):3d} | {r[:, 0].mean():6.1f} +- {r[:, 0].std():5.1f} | "
    f"{np.nanmean(r[:, 1]):6.1f} | {np.nanmean(r[:, 2]):6.1f} | {100 * np.nanmean(r[:, 3]):5.1f}"
  )

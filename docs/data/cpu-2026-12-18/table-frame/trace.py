"""Per-call trace of a Lift policy's failed episodes (diagnostic)."""
import sys
import jax, jax.numpy as jnp, numpy as np
from impjax import checkpoint
from impjax.agents import networks as networks_lib
from impjax.agents.acting import batched

run, n = sys.argv[1], int(sys.argv[2])
seed = int(sys.argv[3]) if len(sys.argv) > 3 else 12345
env, networks, params, step, cfg = checkpoint.load_params(run)
policy = networks_lib.make_inference_fn(networks)
k = env.num_primitives
T = env.episode_control_steps

@jax.jit
def roll(pp, key):
  kr, kl = jax.random.split(key)
  s = batched(env, "reset")(jax.random.split(kr, n))
  def body(s, sk):
    a = policy(pp, s.obs, sk, True)
    needs = s.info["needs_action"].astype(bool)
    ns = batched(env, "control_step")(s, a)
    d = ns.data
    out = dict(needs=needs, a=a, done=ns.info["primitive_done"], epdone=ns.done,
               grasped=jax.vmap(env.grasped)(d), cube=jax.vmap(env.cube_pos)(d),
               ee=jax.vmap(lambda x: env.ee_pose(x)[0])(d), width=jax.vmap(env.gripper_opening)(d),
               succ=ns.metrics["success"], rew=ns.reward, tz=ns.info["table_z"],
               K=ns.info["stiffness"])
    return ns, out
  _, tr = jax.lax.scan(body, s, jax.random.split(kl, T))
  return tr

# Same key layout as evaluate_run's evaluator: key -> (reset, roll)
tr = jax.device_get(roll(params.policy, jax.random.PRNGKey(seed)))
names = env.primitive_names
succ_any = np.zeros(n, bool)
ended = np.zeros(n, bool)
for t in range(T):
  succ_any |= (tr["succ"][t] > 0.5) & ~ended
  ended |= tr["epdone"][t] > 0.5
print("success", succ_any.mean(), "step", step)
np.savez(sys.argv[4] if len(sys.argv) > 4 else "/work/diag/trace_out.npz", **{kk: np.asarray(v) for kk, v in tr.items()}, succ_any=succ_any)
for e in np.where(~succ_any)[0][:8]:
  print(f"--- env {e}  cube0 {tr['cube'][0,e].round(3)} tz {tr['tz'][0,e]:.3f}")
  start = None
  cnt = 0
  for t in range(T):
    if tr["needs"][t, e]:
      start = t; act = tr["a"][t, e]
    if tr["done"][t, e] and start is not None:
      cnt += 1
      if cnt > 14: break
      p = int(np.argmax(act[:k]))
      print(f"{names[p]:7s} t{start:3d}-{t:3d} par {np.round(act[k:k+4],2)} ee {tr['ee'][t,e].round(3)} cube {tr['cube'][t,e].round(3)} "
            f"grasp {int(tr['grasped'][t,e])} w {tr['width'][t,e]:.3f} r {tr['rew'][t,e]:.2f}")
    if tr["epdone"][t, e]: break

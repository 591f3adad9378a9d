import json
import sys

import jax
import numpy as np

from impjax import checkpoint
from impjax.agents import acting

run = sys.argv[1]
env, networks, params, step, cfg = checkpoint.load_params(run)
res = {}
for n in (32, 100):
  ev = acting.make_evaluator(
    env, networks, num_envs=n, num_control_steps=env.episode_control_steps, deterministic=True
  )
  keys = {"curve": jax.random.fold_in(jax.random.PRNGKey(cfg["seed"] + 10_000), step)}
  for s in range(3 if n == 32 else 2):
    keys[f"k{s}"] = jax.random.PRNGKey(100 + s)
  for name, k in keys.items():
    out = jax.device_get(ev(params.policy, k))
    res[f"{n}-{name}"] = float(np.mean(np.asarray(out["success"]) > 0.5))
    print(n, name, res[f"{n}-{name}"], flush=True)
json.dump(res, open(run + "/evalprobe.json", "w"))

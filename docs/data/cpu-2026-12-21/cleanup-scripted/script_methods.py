"""A task's scripted solution under each method (IMP-HRL also with its stiffness scaled).

    python script_methods.py cleanup maple:1 imp-hrl:1 imp-hrl:0.4

Each argument is METHOD:SCALE (the script's stiffness times SCALE; MAPLE ignores it and runs
its fixed 150). 32 envs from the starts of tests/test_tasks.py (PRNGKey(7)).
"""

import sys
import time

import jax
import numpy as np

import envs_mjx
from impjax import scripted as S

task = sys.argv[1]
keys = jax.random.split(jax.random.PRNGKey(7), 32)
for arg in sys.argv[2:]:
  method, scale = arg.split(":")
  env = envs_mjx.make(task, method=method)
  reset = jax.jit(jax.vmap(env.reset))
  control = jax.jit(jax.vmap(env.control_step))
  script = [
    S.Call(c.primitive, c.params, tuple(np.asarray(c.stiffness) * float(scale)))
    for c in S.SCRIPTS[task](env)
  ]
  t = time.time()
  st = S.rollout_control(env, reset(keys), S.ScriptPolicy(env, script), control)
  stages = jax.device_get(jax.vmap(env.task_stages)(st))
  row = {"success": float(np.mean(S._np(st.metrics["success"])))}
  row.update({k: float(np.mean(v)) for k, v in stages.items()})
  row["max_force"] = float(np.mean(S._np(st.metrics["max_contact_force"])))
  row["s"] = round(time.time() - t)
  print(method, float(scale), row, flush=True)

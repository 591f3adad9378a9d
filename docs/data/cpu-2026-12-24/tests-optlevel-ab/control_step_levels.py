import sys, time, jax, jax.numpy as jnp, numpy as np
import impjax, envs_mjx
from impjax import scripted as S
task, lvl = sys.argv[1], sys.argv[2]
env = envs_mjx.make(task)
keys = jax.random.split(jax.random.PRNGKey(7), 32)
reset = jax.jit(jax.vmap(env.reset)).lower(keys).compile({"xla_backend_optimization_level": 0})
st = reset(keys)
a = jnp.zeros((32, env.action_size))
t0 = time.time()
lo = jax.jit(jax.vmap(env.control_step)).lower(st, a)
t1 = time.time()
opts = {} if lvl == 'default' else {"xla_backend_optimization_level": int(lvl)}
c = lo.compile(opts)
t2 = time.time()
s = c(st, a); jax.block_until_ready(s)
t3 = time.time()
for _ in range(10): s = c(s, a)
jax.block_until_ready(s); t4 = time.time()
print(f"{task} level={lvl} lower {t1-t0:.1f}s compile {t2-t1:.1f}s first {t3-t2:.2f}s per-step {(t4-t3)/10:.3f}s")

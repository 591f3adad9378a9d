"""Runs a task's scripted solution (:mod:`impjax.scripted`) on a batch and prints its success.

python -m experiments.scripted --task door --num-envs 32
"""

from __future__ import annotations

import argparse
import sys
import time

import jax

from impjax import _xla_flags  # noqa: F401  (sets XLA_FLAGS before JAX starts a backend)
from impjax.scripted import *  # noqa: F403  (the old names, for scripts that import them here)
from impjax.scripted import SCRIPTS, ScriptPolicy, _np, rollout_control, run_script


def main(argv: list[str] | None = None) -> int:
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument("--task", default="lift", choices=sorted(SCRIPTS))
  parser.add_argument("--num-envs", type=int, default=32)
  parser.add_argument("--seed", type=int, default=0)
  parser.add_argument("--method", default="imp-hrl")
  parser.add_argument(
    "--driver",
    default="step",
    choices=("step", "control"),
    help="step: jit(vmap(env.step)), one primitive call per batch step; "
    "control: jit(vmap(env.control_step)), each env starts its next call at once",
  )
  parser.add_argument("--verbose", action="store_true")
  args = parser.parse_args(argv)

  import envs_mjx

  env = envs_mjx.make(args.task, method=args.method)
  reset = jax.jit(jax.vmap(env.reset))
  t0 = time.time()
  states = reset(jax.random.split(jax.random.PRNGKey(args.seed), args.num_envs))
  script = SCRIPTS[args.task](env)
  if args.driver == "step":
    states = run_script(env, states, script, jax.jit(jax.vmap(env.step)), log=args.verbose)
  else:
    states = rollout_control(env, states, ScriptPolicy(env, script))
  success = _np(states.metrics["success"])
  force = _np(states.metrics["max_contact_force"])
  print(
    f"{args.task}: success {success.mean():.3f} ({int(success.sum())}/{args.num_envs}), "
    f"max contact force {force.mean():.1f} N, {time.time() - t0:.1f} s incl. compile"
  )
  return 0


if __name__ == "__main__":
  sys.exit(main())

"""Runs a task's scripted solution (:mod:`impjax.scripted`) on a batch and prints its success.

python -m experiments.scripted --task door --num-envs 32
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import time

import jax
import numpy as np

from impjax import _xla_flags  # noqa: F401  (sets XLA_FLAGS before JAX starts a backend)
from impjax.methods import get_method
from impjax.scripted import *  # noqa: F403  (the old names, for scripts that import them here)
from impjax.scripted import SCRIPTS, ScriptPolicy, _np, rollout_control, run_script


def _stiffness(text: str) -> tuple[float, float, float, float]:
  """`KX,KY,KZ,KPSI` in 1/s^2 (argparse type)."""
  try:
    values = tuple(float(v) for v in text.split(","))
  except ValueError:
    values = ()
  if len(values) != 4 or not all(0 < v < math.inf for v in values):
    raise argparse.ArgumentTypeError(f"expected four positive numbers KX,KY,KZ,KPSI, got {text!r}")
  return values  # type: ignore[return-value]


def _aimed_off(call, offset: np.ndarray):
  """``call`` with its target's x, y moved by ``offset`` (B, 2)."""
  params_fn = call.params

  def shifted(env, states):
    params = np.array(params_fn(env, states), copy=True)
    params[:, :2] += offset
    return params

  return dataclasses.replace(call, params=shifted)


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
  parser.add_argument("--verbose", action="store_true", help="success and stages after each call")
  parser.add_argument(
    "--stiffness",
    type=_stiffness,
    default=None,
    metavar="KX,KY,KZ,KPSI",
    help="every call's initial stiffness (1/s^2) in place of the script's: how the scripted "
    "solution fares with a softer or stiffer arm (methods with a stiffness action only)",
  )
  parser.add_argument(
    "--grasp-aim-error",
    type=float,
    default=0.0,
    metavar="METERS",
    help="aim every grasp call this far off its target, in a random horizontal direction per "
    "env (seeded by --seed): how the scripted solution fares with a learner's imprecise grasp",
  )
  args = parser.parse_args(argv)
  if not 0.0 <= args.grasp_aim_error < 0.2:
    parser.error(f"--grasp-aim-error must be in [0, 0.2) m, got {args.grasp_aim_error}")
  if args.stiffness is not None and not get_method(args.method).stiffness_action:
    parser.error(f"--stiffness needs a method with a stiffness action, not {args.method!r}")

  import envs_mjx

  env = envs_mjx.make(args.task, method=args.method)
  ctrl = env.config.controller
  if args.stiffness is not None and not all(ctrl.k_min <= k <= ctrl.k_max for k in args.stiffness):
    # The action encodes stiffness in the controller's range and clips beyond it (scripted.encode).
    parser.error(
      f"--stiffness values must be within the controller's [{ctrl.k_min:g}, {ctrl.k_max:g}] "
      f"1/s^2, got {','.join(f'{k:g}' for k in args.stiffness)}"
    )
  reset = jax.jit(jax.vmap(env.reset))
  t0 = time.time()
  states = reset(jax.random.split(jax.random.PRNGKey(args.seed), args.num_envs))
  script = SCRIPTS[args.task](env)
  if args.stiffness is not None:
    script = [dataclasses.replace(call, stiffness=args.stiffness) for call in script]
  if args.grasp_aim_error > 0.0:
    angle = np.random.default_rng(args.seed).uniform(0.0, 2.0 * np.pi, args.num_envs)
    offset = args.grasp_aim_error * np.stack([np.cos(angle), np.sin(angle)], -1)
    script = [_aimed_off(call, offset) if call.primitive == "grasp" else call for call in script]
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

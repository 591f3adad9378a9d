"""Where the exported runtime's closed-loop success departs from ``impjax eval`` (issue #20).

``python -m experiments.deploy_gap RUN [--episodes 100] [--kind params|best] [--json OUT]``

Evaluates one run three ways on the same number of fresh episodes and prints them side by side:

1. ``mjx``: ``impjax eval`` (the training env, MJX physics, JAX policy);
2. ``env-c``: the same env with ``backend="c"`` (MuJoCo C physics under the env's own
   controller, primitives and reset; JAX policy);
3. ``closed-loop``: the exported numpy runtime driving MuJoCo C through ``impjax.deploy_sim``
   (the runtime's primitives and adaptive law, a numpy impedance controller, the scene's own
   reset randomisation).

(1) vs (2) isolates the physics engine; (2) vs (3) the runtime, the numpy controller and the
scene. Not a test: the figures are measurements of one trained policy.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time


def mjx_and_c_env(run_dir: str, episodes: int, kind: str, seed: int) -> dict[str, float]:
  import jax
  import numpy as np

  import envs_mjx
  from impjax import checkpoint
  from impjax.agents import acting

  run = checkpoint.load_params(run_dir, kind)
  cfg = run.config
  out = {}
  for name, overrides in (("mjx", {}), ("env-c", {"backend": "c"})):
    env = envs_mjx.make(
      cfg["task"], method=cfg["method"], **{**cfg.get("env_overrides", {}), **overrides}
    )
    evaluator = acting.make_evaluator(
      env, run.networks, num_envs=episodes, num_control_steps=env.episode_control_steps
    )
    t0 = time.time()
    res = jax.device_get(evaluator(run.params.policy, jax.random.PRNGKey(seed)))
    out[name] = float(np.mean(np.asarray(res["success"]) > 0.5))
    out[f"{name}_s"] = time.time() - t0
  return out


def closed_loop(run_dir: str, episodes: int, kind: str, seed: int) -> dict[str, float]:
  from impjax import deploy_sim, export

  with tempfile.TemporaryDirectory(prefix="impjax-export-") as tmp:
    export.export_run(run_dir, tmp, kind)
    t0 = time.time()
    res = deploy_sim.closed_loop(tmp, episodes, seed=seed)
  return {"closed-loop": res["success_rate"], "closed-loop_s": time.time() - t0}


def main(argv: list[str] | None = None) -> int:
  p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  p.add_argument("run_dir")
  p.add_argument("--episodes", type=int, default=100)
  p.add_argument("--kind", default="params", choices=("params", "best"))
  p.add_argument("--seed", type=int, default=12345)
  p.add_argument("--json", default=None)
  args = p.parse_args(argv)
  rows = {
    **closed_loop(args.run_dir, args.episodes, args.kind, args.seed),
    **mjx_and_c_env(args.run_dir, args.episodes, args.kind, args.seed),
  }
  print(f"{'evaluation':<14}{'success':>9}{'seconds':>9}   ({args.episodes} episodes each)")
  for name in ("mjx", "env-c", "closed-loop"):
    print(f"{name:<14}{rows[name]:>9.2f}{rows[name + '_s']:>9.1f}")
  if args.json:
    with open(args.json, "w") as f:
      json.dump({"run_dir": args.run_dir, "episodes": args.episodes, "kind": args.kind, **rows}, f)
  return 0


if __name__ == "__main__":
  sys.exit(main())

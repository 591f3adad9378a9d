"""How long must the high-entropy phase last? Env steps until a near-uniform policy has put each
task's first stage rewards (grasp, handle turn, wiped stain, can grasp) into the replay.

``python -m experiments.entropy_phase [--tasks lift,door,wipe,cleanup] [--num-envs 32]
[--env-steps 100000] [--json out.json]``

During the entropy phase the primitive choice is near uniform (target 0.97 log K) and the
parameter entropy target is 0, so uniform random actions (valid by SPEC) stand in for it. The
batch runs ``acting.control_step`` (each env starts its next call at once, as in training) and
counts, over the stored transitions (primitive ends), the calls whose end state shows the stage:

- lift: the cube grasped (both pads touch it);
- door: the handle turned by more than 0.1 rad;
- wipe: at least one marker wiped;
- cleanup: the can grasped.

Prints env steps to the 1st, 10th and 50th such transition per task and writes them as JSON.
The `fast` preset's `entropy_schedule_env_steps` is chosen from this (docs/design.md).

``--all-stages`` counts every entry of the task's ``task_stages`` instead (Cleanup: jello at
target, can grasped, lifted, in the box), each with its own 1st/10th/50th, and runs the whole
``--env-steps``: how long uniform calls take to put a task's later stages into the replay.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

import envs_mjx
from envs_mjx import wipe
from impjax.agents import acting

COUNTS = (1, 10, 50)


def stage_reached(task: str, env, state) -> jax.Array:
  """[N] bool: the env's state shows the task's first stage."""
  data = state.data
  if task in ("lift", "cleanup"):
    return jax.vmap(env.grasped)(data) > 0.5
  if task == "door":
    return jnp.abs(data.qpos[:, env._handle_q]) > 0.1
  if task == "wipe":
    return jnp.sum(state.info["alive"], axis=-1) < wipe.NUM_MARKERS
  raise ValueError(f"no stage for task {task!r}")


def stage_hits(task: str, env, state, all_stages: bool) -> dict[str, jax.Array]:
  """{stage: [N] bool}: the task's first stage, or every entry of its ``task_stages``."""
  if not all_stages:
    return {"first": stage_reached(task, env, state)}
  return jax.vmap(env.task_stages)(state)


def _first_reached(counts: list[int], steps_per_row: int) -> dict[str, int | None]:
  """Env steps at which the running count of ``counts`` (one entry per control step of the
  batch) first reaches each of COUNTS."""
  total = np.cumsum(counts)
  out = {}
  for c in COUNTS:
    i = np.flatnonzero(total >= c)
    out[str(c)] = int((i[0] + 1) * steps_per_row) if i.size else None
  return out


def measure(
  task: str, num_envs: int, env_steps: int, seed: int = 0, all_stages: bool = False
) -> dict:
  env = envs_mjx.make(task)
  rollout = acting.init_rollout(env, jax.random.split(jax.random.PRNGKey(seed), num_envs))

  def policy(params, obs, key):
    return jax.random.uniform(key, (obs.shape[0], env.action_size), minval=-1.0, maxval=1.0)

  @jax.jit
  def chunk(rollout, key):
    def body(r, k):
      r, _, mask, _ = acting.control_step(env, policy, None, r, k)
      hits = {
        n: jnp.sum(mask & v) for n, v in stage_hits(task, env, r.env_state, all_stages).items()
      }
      return r, (hits, jnp.sum(mask))

    return jax.lax.scan(body, rollout, jax.random.split(key, 50))

  hits: dict[str, list[int]] = {}  # per stage, one count per control step of the batch
  control_steps, transitions = 0, 0
  t0 = time.time()
  key = jax.random.PRNGKey(seed + 1)
  # The first stage alone stops at its 50th transition; --all-stages runs the whole budget.
  while control_steps * num_envs < env_steps:
    key, k = jax.random.split(key)
    rollout, (h, m) = chunk(rollout, k)
    for n, v in h.items():
      hits.setdefault(n, []).extend(int(x) for x in np.asarray(v))
    control_steps += len(m)
    transitions += int(np.sum(m))
    if not all_stages and sum(hits["first"]) >= COUNTS[-1]:
      break
  row = {
    "task": task,
    "num_envs": num_envs,
    "env_steps_run": control_steps * num_envs,
    "transitions": transitions,
    "seconds": time.time() - t0,
  }
  if not all_stages:
    return {
      **row,
      "stage_transitions": sum(hits["first"]),
      "env_steps_to": _first_reached(hits["first"], num_envs),
    }
  row["stages"] = {
    n: {"transitions": sum(v), "env_steps_to": _first_reached(v, num_envs)} for n, v in hits.items()
  }
  return row


def main(argv: list[str] | None = None) -> int:
  p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  p.add_argument("--tasks", default="lift,door,wipe,cleanup")
  p.add_argument("--num-envs", type=int, default=32)
  p.add_argument("--env-steps", type=int, default=100_000, help="give up after this many")
  p.add_argument("--seed", type=int, default=0)
  p.add_argument("--json", default=None)
  p.add_argument(
    "--all-stages", action="store_true", help="count every task_stages entry, not the first"
  )
  args = p.parse_args(argv)
  rows = []
  print(
    f"{'task':<8} {'stage':<16} {'1st':>8} {'10th':>8} {'50th':>8} {'stage/all transitions':>24}"
  )
  for task in args.tasks.split(","):
    r = measure(task, args.num_envs, args.env_steps, args.seed, args.all_stages)
    rows.append(r)
    ran = r["env_steps_run"]
    stages = r["stages"] if "stages" in r else {"first": r}  # a task without stages: none
    for name, st in stages.items():
      to = st["env_steps_to"]
      cells = [str(to[str(c)]) if to[str(c)] is not None else f">{ran}" for c in COUNTS]
      n = st["stage_transitions"] if "stage_transitions" in st else st["transitions"]
      print(
        f"{task:<8} {name:<16} {cells[0]:>8} {cells[1]:>8} {cells[2]:>8} "
        f"{n:>12}/{r['transitions']:<11}",
        flush=True,
      )
  if args.json:
    with open(args.json, "w") as f:
      json.dump({"device": str(jax.devices()[0]), "rows": rows}, f, indent=1)
  return 0


if __name__ == "__main__":
  sys.exit(main())

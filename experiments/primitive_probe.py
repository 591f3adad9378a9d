"""What a trained run's critic and actor make of each primitive at one point of its episodes.

python -m experiments.primitive_probe RUN --prefix-calls 2 --num-envs 32 [--json OUT.json]

The run's deterministic policy makes ``--prefix-calls`` calls on a batch of fresh episodes
(the eval's resets, seed ``--seed``), then the task script's ``--script-calls``. From that state
each candidate call runs once on a copy of the batch: every primitive with the policy's own
parameters for it (its head's mean), and every call of the task's scripted solution
(:mod:`impjax.scripted`, parameters from the current state, laid out as the critics saw actions
in training; with a stiffness in the action, once more with the policy's stiffness). Per
candidate the table gives the policy's probability of the primitive, the critics' value
min(Q1, Q2) of the call at the decision, the primitive reward the call then earned and its
affordance term ``-15 (1 - a)`` (above 0 only where the coupling pays a compliance bonus), the
call's initial stiffness (where the action carries one), and the task stages reached right
after it. A call the critic ranks below the policy's choice while it
pays more points at the critic (it has not learnt what the call is worth); one it ranks above,
that the policy does not pick, points at the actor.
"""

from __future__ import annotations

import argparse
import functools
import sys

import jax
import jax.numpy as jnp
import numpy as np

import envs_mjx
from impjax import (
  _xla_flags,  # noqa: F401  (sets XLA_FLAGS before JAX starts a backend)
  affordance,
  checkpoint,
  cli_args,
)
from impjax.agents import networks as networks_lib
from impjax.primitives import POSITION_PARAM_DIM, PRIMITIVE_NAMES
from impjax.scripted import SCRIPTS, _np, encode, primitive_origins


def policy_outputs(run, obs: jax.Array) -> tuple[np.ndarray, np.ndarray]:
  """The policy at ``obs``: primitive probabilities [B, K] and each head's parameters
  tanh(mean) [B, K, P] (what the deterministic policy plays for that primitive)."""
  logits, mean, _ = run.networks.policy_network.apply(run.params.policy, obs)
  return _np(jax.nn.softmax(logits, axis=-1)), _np(jnp.tanh(mean))


def policy_candidates(run, own: np.ndarray) -> dict[str, jax.Array]:
  """Each primitive with the policy's parameters for it (``own``): name -> [B, A] actions."""
  k, batch = run.networks.num_primitives, own.shape[0]
  return {
    f"policy {name}": networks_lib.assemble_action(jnp.full((batch,), i), jnp.asarray(own[:, i]), k)
    for i, name in enumerate(run.env.primitive_names)
  }


def script_actions(run, call, states, own: np.ndarray) -> list[jax.Array]:
  """One scripted call with its parameters from the current state, laid out as the critics saw
  actions in training: a one-hot primitive (`encode` writes -1 for the others) and, in the
  parameter dims the primitive does not read, the policy's own values for it (``own``; the
  critics see every dim). With a stiffness in the action, a second action: the same call with
  the policy's stiffness for that primitive in place of the script's."""
  env = run.env
  batch, k = states.obs.shape[0], env.num_primitives
  params = call.params(env, states) if call.params is not None else None
  origin = primitive_origins(env, states)
  theta = encode(env, call.primitive, params, call.stiffness, batch, origin)[:, k:]
  local = env.primitive_names.index(call.primitive)
  n = POSITION_PARAM_DIM[PRIMITIVE_NAMES.index(call.primitive)]
  stiffness_dims = 4 if env.method.stiffness_action else 0
  theta[:, n + stiffness_dims :] = own[:, local, n + stiffness_dims :]
  primitive = jnp.full((batch,), local)
  actions = [networks_lib.assemble_action(primitive, jnp.asarray(theta), k)]
  if stiffness_dims:
    theta[:, n : n + stiffness_dims] = own[:, local, n : n + stiffness_dims]
    actions.append(networks_lib.assemble_action(primitive, jnp.asarray(theta), k))
  return actions


def script_candidates(run, script, states, own: np.ndarray) -> dict[str, jax.Array]:
  """Every call of the task's script (`script_actions`), named by its index and primitive."""
  out = {}
  for i, call in enumerate(script):
    name = f"script {i} {call.primitive}"
    as_scripted, *at_policy_stiffness = script_actions(run, call, states, own)
    out[name] = as_scripted
    if at_policy_stiffness:
      out[f"{name}, policy's stiffness"] = at_policy_stiffness[0]
  return out


def _counts(names: list[str]) -> dict[str, int]:
  values, counts = np.unique(names, return_counts=True)
  return {str(v): int(c) for v, c in zip(values, counts, strict=True)}


def _stage_fractions(env, states) -> dict[str, float]:
  stages = jax.device_get(jax.vmap(env.task_stages)(states))
  return {s: float(np.mean(v)) for s, v in sorted(stages.items())}


def probe(
  run_dir: str,
  prefix_calls: int,
  num_envs: int,
  seed: int,
  script_calls: tuple[int, ...] = (),
  env_overrides: dict | None = None,
) -> dict:
  """The probe's record (see the module doc). ``env_overrides`` rebuild the run's env with these
  settings over the recorded ones (e.g. another stiffness coupling): the same policy, critics and
  resets, each call's reward scored as that env scores it."""
  run = checkpoint.load_params(run_dir)
  if env_overrides:
    recorded = checkpoint.recorded_env_overrides(run.config)
    try:  # an unknown option or a value TaskConfig refuses, in one line
      env = envs_mjx.make(
        run.config["task"], method=run.config["method"], **{**recorded, **env_overrides}
      )
    except ValueError as e:
      raise SystemExit(f"--env: {e}") from None
    if env.observation_size != run.env.observation_size:
      raise SystemExit(f"--env {env_overrides}: the observation changes; the policy cannot read it")
    run = run._replace(env=env)
  env = run.env
  if run.params.q is None:
    raise SystemExit(f"{run_dir}: its params/ hold no critics (a policy-only record)")
  script = SCRIPTS[run.config["task"]](env)
  bad = [i for i in script_calls if not 0 <= i < len(script)]
  if bad:
    raise SystemExit(f"--script-calls: the script has calls 0..{len(script) - 1}, got {bad}")
  step = jax.jit(jax.vmap(env.step))
  states = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(seed), num_envs))
  deterministic = networks_lib.make_inference_fn(run.networks)
  k = env.num_primitives
  prefix = []
  for _ in range(prefix_calls):  # the eval's policy: argmax primitive, tanh(mean) parameters
    action = deterministic(run.params.policy, states.obs, jax.random.PRNGKey(0), True)
    prefix.append([env.primitive_names[i] for i in _np(jnp.argmax(action[:, :k], axis=-1))])
    states = step(states, action)
  for i in script_calls:  # then these calls of the task's script, in this order
    own = policy_outputs(run, states.obs)[1]
    prefix.append([f"script {i} {script[i].primitive}"] * num_envs)
    states = step(states, script_actions(run, script[i], states, own)[0])
  probs, own = policy_outputs(run, states.obs)
  candidates = policy_candidates(run, own) | script_candidates(run, script, states, own)
  # each action's initial stiffness [B, 4], decoded as the env does
  initial_stiffness = jax.jit(jax.vmap(lambda a: env.initial_stiffness(*env.decode_action(a)[:2])))
  affordance_term = jax.jit(
    functools.partial(affordance.affordance_penalty, factor=env.config.aff_penalty)
  )
  q_fn = jax.jit(lambda obs, a: jnp.min(run.networks.q_network.apply(run.params.q, obs, a), -1))
  rows = []
  for name, action in candidates.items():
    after = step(states, action)
    row = {
      "candidate": name,
      "q": float(np.mean(_np(q_fn(states.obs, action)))),
      "reward": float(np.mean(_np(after.reward))),
      # the reward's affordance term -15 (1 - a): positive only where the coupling pays a bonus
      "affordance_term": float(np.mean(_np(affordance_term(after.info["affordance"])))),
      "stages_after": _stage_fractions(env, after),
    }
    if env.method.stiffness_action:  # the call's initial K (x, y, z, yaw), batch mean
      row["stiffness"] = [float(v) for v in np.mean(_np(initial_stiffness(action)), axis=0)]
    if name.startswith("policy "):
      row["prob"] = float(np.mean(probs[:, env.primitive_names.index(name.split()[1])]))
    rows.append(row)
  return {
    "run_dir": run_dir,
    "params_epoch": run.step,
    "num_envs": num_envs,
    "seed": seed,
    "prefix_calls": prefix_calls,
    "script_calls": list(script_calls),
    "env_overrides": dict(env_overrides or {}),
    "prefix_primitives": [_counts(p) for p in prefix],
    "stages_at_decision": _stage_fractions(env, states),
    "candidates": rows,
  }


def format_table(result: dict) -> str:
  stage_names = sorted(result["candidates"][0]["stages_after"])
  head = "| candidate | policy prob | min Q at the decision | primitive reward | "
  head += "of it affordance | initial K (x, y, z, yaw) | "
  head += " | ".join(f"{s} after" for s in stage_names) + " |"
  lines = [head, "|" + "---|" * (6 + len(stage_names))]
  for r in result["candidates"]:
    prob = f"{r['prob']:.3f}" if "prob" in r else ""
    cells = [r["candidate"], prob, f"{r['q']:.1f}", f"{r['reward']:.2f}"]
    cells.append(f"{r['affordance_term']:+.2f}")
    cells.append(", ".join(f"{v:.0f}" for v in r["stiffness"]) if "stiffness" in r else "")
    cells += [f"{100 * r['stages_after'][s]:.0f} %" for s in stage_names]
    lines.append("| " + " | ".join(cells) + " |")
  return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument("run_dir")
  parser.add_argument("--prefix-calls", type=int, default=0)
  parser.add_argument(
    "--script-calls",
    default="",
    help="comma-separated indices of the task script's calls to run after the policy's "
    "prefix calls (e.g. 0 = Cleanup's can grasp), before the probe",
  )
  parser.add_argument("--num-envs", type=int, default=32)
  parser.add_argument("--seed", type=int, default=12345)
  parser.add_argument("--json", default=None, help="also write the result here")
  parser.add_argument(
    "--env",
    action="append",
    default=[],
    metavar="KEY=VALUE",
    help="score the calls with this env setting over the run's (e.g. coupling_tax=true)",
  )
  args = parser.parse_args(argv)
  try:
    env_overrides = cli_args.parse_overrides(args.env, "env")
  except ValueError as e:
    parser.error(str(e))
  if args.prefix_calls < 0 or args.num_envs < 1:
    parser.error("--prefix-calls must be >= 0 and --num-envs >= 1")
  try:
    script_calls = tuple(int(i) for i in args.script_calls.split(",") if i.strip())
  except ValueError:
    parser.error(f"--script-calls: comma-separated integers, got {args.script_calls!r}")
  try:  # a folder that is not a run says so in one line, as `impjax eval` does
    checkpoint.check_run(args.run_dir)
  except (FileNotFoundError, ValueError) as e:
    parser.error(str(e))
  result = probe(
    args.run_dir, args.prefix_calls, args.num_envs, args.seed, script_calls, env_overrides
  )
  prefix = ", ".join(str(p) for p in result["prefix_primitives"]) or "none"
  print(f"{args.run_dir} (params of epoch {result['params_epoch']}), {args.num_envs} episodes")
  print(f"prefix calls (policy, then script): {prefix}")
  print(f"stages at the decision: {result['stages_at_decision']}")
  if env_overrides:
    print(f"calls scored with --env {env_overrides}")
  print(format_table(result))
  if args.json:
    checkpoint.write_json(args.json, result)
    print(f"wrote {args.json}")
  return 0


if __name__ == "__main__":
  sys.exit(main())

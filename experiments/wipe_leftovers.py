"""Where are the stains a Wipe policy leaves? The markers alive when its episodes end.

``python -m experiments.wipe_leftovers RUN [--episodes 40] [--kind params|best] [--late 10]
[--json OUT]``

A Wipe policy that wipes 90 % of the stain in nearly every episode but all of it in few stalls
on the last markers. This evaluates the run's policy on fresh episodes (as ``impjax eval``) and
reads each failed episode's markers at its last control step: how many are left, in how many
groups (single linkage at the pad's footprint radius: markers closer than that are one target),
and how far the centroid of the markers left, which is all the policy observes of them (SPEC:
fraction wiped, centroid, radius) and where its reach/push keypoints sit, lies from the nearest
one. A centroid farther than the footprint radius from every marker left is "off the stain":
pushing at it wipes nothing, and the observation does not say where the markers are.

It also splits every episode's primitive calls into an early phase and a late one (the calls
that start with ``--late`` markers or fewer left) and reports per primitive how many calls
touched the table, where their start point was aimed (height above the table, from the call's
parameters) and how many markers each wiped: a policy that presses early and hovers late aims
its late strokes above the table.
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
from typing import Any

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components


def leftover_groups(points: np.ndarray, link: float) -> np.ndarray:
  """Group labels (0..G-1) of ``points`` [n, 2] under single linkage at distance ``link``: the
  connected components of the graph joining points closer than ``link``."""
  d = np.linalg.norm(points[:, None] - points[None], axis=-1)
  return connected_components(csr_matrix(d < link), directed=False)[1]


def episode_leftovers(alive: np.ndarray, markers: np.ndarray, tool: np.ndarray, radius: float):
  """One episode's markers left (``alive`` [M] in path order, ``markers`` [M, 3], the pad's
  last position ``tool`` [3]): ``{left, groups, centroid_gap, tool_gap, at_path_ends}`` with the
  gaps in m (nearest marker left to the centroid of those left, to the pad) and the fraction of
  them in the first or last tenth of the path; None when none is left."""
  idx = np.flatnonzero(alive > 0.5)
  if idx.size == 0:
    return None
  xy = markers[idx, :2]
  centroid = xy.mean(0)
  m = len(alive)
  return {
    "left": int(idx.size),
    "groups": int(leftover_groups(xy, radius).max() + 1),
    "centroid_gap": float(np.min(np.linalg.norm(xy - centroid, axis=-1))),
    "tool_gap": float(np.min(np.linalg.norm(xy - tool[:2], axis=-1))),
    "at_path_ends": float(np.mean((idx < m / 10) | (idx >= m - m / 10))),
  }


def summarize(rows: list[dict[str, Any]], radius: float) -> dict[str, Any]:
  """Medians over the failed episodes and the fraction whose centroid is off the stain."""
  if not rows:
    return {"failed": 0}
  col = {k: np.array([r[k] for r in rows], float) for k in rows[0]}
  return {
    "failed": len(rows),
    **{f"median_{k}": float(np.median(v)) for k, v in col.items()},
    "multi_group": float(np.mean(col["groups"] > 1)),
    "centroid_off_stain": float(np.mean(col["centroid_gap"] > radius)),
  }


def call_phases(trace: dict[str, np.ndarray], lengths: np.ndarray, late: int) -> list[dict]:
  """One row per primitive call of each env's first episode (``trace``: `make_evaluator`'s
  per-step arrays [N, T] from `_call_trace`, cut at ``lengths``): primitive, phase ('late' when
  the call started with ``late`` markers or fewer left), touched, aim height (m above the table)
  and xy distance from the aim to the nearest marker left (m),
  lowest pad height, markers wiped, initial Kz and transition reward. Calls that start with
  none left are skipped."""
  rows = []
  for i, n in enumerate(lengths):
    starts = [int(t) for t in np.flatnonzero(trace["needs"][i, :n])] + [int(n)]
    for a, b in itertools.pairwise(starts):
      left = trace["left_before"][i, a]
      if left == 0:
        continue
      rows.append(
        {
          "primitive": int(trace["primitive"][i, a]),
          "phase": "late" if left <= late else "early",
          "touched": bool(trace["contact"][i, a:b].max() > 0.5),
          "aim_height": float(trace["aim_height"][i, a]),
          "aim_gap": float(trace["aim_gap"][i, a]),
          "lowest_pad": float(trace["pad_height"][i, a:b].min()),
          "wiped": float(left - trace["left_after"][i, b - 1]),
          "stiffness_z": float(trace["stiffness_z"][i, a]),
          "reward": float(trace["reward"][i, b - 1]),
        }
      )
  return rows


def _mean_or_nan(values: list[float]) -> float:
  return float(np.mean(values)) if values else float("nan")


def phase_table(rows: list[dict], names: tuple[str, ...]) -> list[dict[str, Any]]:
  """Per (phase, primitive): calls, touched fraction, median aim height, aim-to-marker distance
  and lowest pad height (m),
  markers wiped per call, median initial Kz, mean transition reward of the calls that touched
  the table and of those that did not (nan where there are none)."""
  out = []
  for phase in ("early", "late"):
    for k, name in enumerate(names):
      sel = [r for r in rows if r["phase"] == phase and r["primitive"] == k]
      if not sel:
        continue
      out.append(
        {
          "phase": phase,
          "primitive": name,
          "calls": len(sel),
          "touched": float(np.mean([r["touched"] for r in sel])),
          "median_aim_height": float(np.median([r["aim_height"] for r in sel])),
          "median_aim_gap": float(np.median([r["aim_gap"] for r in sel])),
          "median_lowest_pad": float(np.median([r["lowest_pad"] for r in sel])),
          "wiped_per_call": float(np.mean([r["wiped"] for r in sel])),
          "median_stiffness_z": float(np.median([r["stiffness_z"] for r in sel])),
          "reward_touched": _mean_or_nan([r["reward"] for r in sel if r["touched"]]),
          "reward_untouched": _mean_or_nan([r["reward"] for r in sel if not r["touched"]]),
        }
      )
  return out


def _call_trace(env) -> Any:
  """`make_evaluator` trace_fn: per control step, what `call_phases` reads."""
  import jax
  import jax.numpy as jnp

  from impjax.primitives.library import reach_point

  cfg = env.config.primitives

  def trace_fn(s, action, ns):
    prim = ns.info["prim"]  # latched this step where s needed an action
    aim = jax.vmap(lambda k, p: reach_point(k, p, cfg))(prim.prim_id, prim.params)
    aim = aim + jax.vmap(env.primitive_origin)(ns.info)
    # xy distance from the aim to the nearest marker left when the call starts (inf: none).
    to_markers = jnp.linalg.norm(s.info["markers"][..., :2] - aim[:, None, :2], axis=-1)
    aim_gap = jnp.min(jnp.where(s.info["alive"] > 0.5, to_markers, jnp.inf), axis=-1)
    return {
      "needs": s.info["needs_action"],
      "primitive": jnp.argmax(action[:, : env.num_primitives], axis=-1),
      "left_before": jnp.sum(s.info["alive"], -1),
      "left_after": jnp.sum(ns.info["alive"], -1),
      "contact": ns.info["contact_prev"],
      "aim_height": aim[:, 2] - ns.info["table_z"],
      "aim_gap": aim_gap,
      "pad_height": ns.info["tool_prev"][:, 2] - ns.info["table_z"],
      "stiffness_z": ns.info["stiffness"][:, 2],  # the call's initial Kz on its latch step
      "reward": ns.reward,  # the call's transition reward on its last step, 0 before
    }

  return trace_fn


def lowered_late_push(
  env, info: dict, action: Any, late: int, aim: float, depth: float, at_centroid: bool = False
) -> Any:
  """One env's ``action`` as `pressing_late` changes it: where the call it starts is a push with
  ``late`` markers or fewer left, its start no higher than ``aim`` m above the table (and with
  ``at_centroid`` over the centroid of the markers left) and its end no shallower than
  ``depth`` m below the start; every other action as it was."""
  import jax.numpy as jnp

  k = env.num_primitives
  push = list(env.primitive_names).index("push")
  lo, hi = (jnp.asarray(b) for b in env.config.primitives.grasp_push_xyz_bounds)
  _, centroid, _ = env.stain_stats(info)
  start = centroid.at[2].set(info["table_z"] + aim) - env.primitive_origin(info)
  theta = 2.0 * (start - lo) / (hi - lo) - 1.0  # the push start's normalised parameters
  dz_scale = env.config.primitives.push_delta_scale[2]
  lowered = action.at[k + 2].min(theta[2]).at[k + 5].min(depth / dz_scale)
  if at_centroid:
    lowered = lowered.at[k : k + 2].set(theta[:2])
  is_late_push = (
    info["needs_action"] & (jnp.sum(info["alive"]) <= late) & (jnp.argmax(action[:k]) == push)
  )
  return jnp.where(is_late_push, lowered, action)


def pressing_late(env, late: int, aim: float, depth: float, at_centroid: bool = False) -> Any:
  """An intervention, for a causal check: a copy of Wipe ``env`` whose late push calls are
  lowered (and aimed) by `lowered_late_push`; the policy's other parameters and calls are its
  own. If a policy that stalls on the last markers succeeds once its late pushes are lowered
  (and aimed), that is what stops it."""
  import copy

  step = type(env).control_step

  def control_step(self, state, action):
    action = lowered_late_push(self, state.info, action, late, aim, depth, at_centroid)
    return step(self, state, action)

  out = copy.copy(env)
  out.__dict__.pop("_impjax_batched", None)  # its own jitted batched methods
  out.__class__ = type(
    f"PressingLate{type(env).__name__}", (type(env),), {"control_step": control_step}
  )
  return out


def evaluate_leftovers(
  run_dir: str,
  episodes: int,
  kind: str,
  seed: int,
  late: int = 10,
  press_late: tuple[float, float] | None = None,
  at_centroid: bool = False,
) -> dict[str, Any]:
  import jax

  from impjax import checkpoint
  from impjax.agents import acting

  if at_centroid and press_late is None:  # before the run is read: the cheaper message first
    raise ValueError("--at-centroid changes the late pushes of --press-late: give both")
  run = checkpoint.load_params(run_dir, kind)
  if run.config["task"] != "wipe":
    raise ValueError(f"{run_dir} is a {run.config['task']} run; this reads Wipe's markers")
  env = run.env if press_late is None else pressing_late(run.env, late, *press_late, at_centroid)
  evaluator = acting.make_evaluator(
    env,
    run.networks,
    num_envs=episodes,
    num_control_steps=env.episode_control_steps,
    final_fn=lambda s: {k: s.info[k] for k in ("alive", "markers", "tool_prev")},
    trace_fn=_call_trace(env),
  )
  out = jax.device_get(evaluator(run.params.policy, jax.random.PRNGKey(seed)))
  final = {k: np.asarray(v) for k, v in out["final"].items()}
  success = np.asarray(out["success"]) > 0.5
  rows = []
  for i in np.flatnonzero(~success):
    row = episode_leftovers(
      final["alive"][i], final["markers"][i], final["tool_prev"][i], env.tool_radius
    )
    if row is not None:  # wiped clean after the success flag's last step: none here
      rows.append(row)
  trace = {k: np.asarray(v) for k, v in out["trace"].items()}
  calls = call_phases(trace, np.asarray(out["episode_length"]), late)
  return {
    "run_dir": run_dir,
    "params_epoch": run.step,
    "episodes": episodes,
    "success_rate": float(success.mean()),
    "footprint_radius_m": env.tool_radius,
    "late_markers": late,
    "press_late": press_late,
    "at_centroid": at_centroid,
    "summary": summarize(rows, env.tool_radius),
    "calls_by_phase": phase_table(calls, env.primitive_names),
    "failed_episodes": rows,
  }


def format_table(r: dict[str, Any]) -> str:
  s = r["summary"]
  lines = [
    f"{r['run_dir']} (params of epoch {r['params_epoch']}): {r['episodes']} episodes, "
    f"success {100 * r['success_rate']:.0f} %, {s['failed']} failed",
  ]
  if r.get("press_late"):
    aim, depth = r["press_late"]
    lines.append(
      f"  intervention: pushes from {r['late_markers']} markers left aimed at most "
      f"{100 * aim:.1f} cm above the table, pressing {100 * -depth:.1f} cm"
      + (", started over the centroid of the markers left" if r.get("at_centroid") else "")
    )
  if s["failed"]:
    lines += [
      f"  markers left (median)           {s['median_left']:.0f}",
      f"  groups of them (median)         {s['median_groups']:.0f}; more than one in "
      f"{100 * s['multi_group']:.0f} % of the failures",
      f"  centroid to nearest left        {100 * s['median_centroid_gap']:.1f} cm (median); off "
      f"the stain (> {100 * r['footprint_radius_m']:.0f} cm) in "
      f"{100 * s['centroid_off_stain']:.0f} %",
      f"  pad at the end to nearest left  {100 * s['median_tool_gap']:.1f} cm (median)",
      f"  in the path's first/last tenth  {100 * s['median_at_path_ends']:.0f} % (median)",
    ]
  lines += [
    f"calls of every episode; late: starting with {r['late_markers']} markers or fewer left",
    f"  {'phase':<6} {'primitive':<9} {'calls':>5} {'touched':>8} {'aim (cm)':>9} {'off (cm)':>8} "
    f"{'lowest (cm)':>11} {'wiped/call':>10} {'Kz':>6} {'reward: touched':>15} {'untouched':>9}",
  ]
  for c in r["calls_by_phase"]:
    lines.append(
      f"  {c['phase']:<6} {c['primitive']:<9} {c['calls']:>5} {100 * c['touched']:>7.0f}% "
      f"{100 * c['median_aim_height']:>9.1f} {100 * c['median_aim_gap']:>8.1f} "
      f"{100 * c['median_lowest_pad']:>11.1f} "
      f"{c['wiped_per_call']:>10.2f} {c['median_stiffness_z']:>6.0f} "
      f"{c['reward_touched']:>15.2f} {c['reward_untouched']:>9.2f}"
    )
  return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
  p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  p.add_argument("run_dir")
  p.add_argument("--episodes", type=int, default=40)
  p.add_argument("--kind", default="params", choices=("params", "best"))
  p.add_argument("--seed", type=int, default=12345)
  p.add_argument("--late", type=int, default=10, help="markers left that start the late phase")
  p.add_argument(
    "--press-late",
    type=float,
    nargs=2,
    metavar=("AIM_M", "DEPTH_M"),
    default=None,
    help="intervene: late pushes aimed at most AIM_M above the table, pressing DEPTH_M (< 0)",
  )
  p.add_argument(
    "--at-centroid",
    action="store_true",
    help="with --press-late: those pushes also start over the centroid of the markers left",
  )
  p.add_argument("--json", default=None)
  args = p.parse_args(argv)
  try:
    from impjax import validation

    validation.check_args(
      args,
      {
        "episodes": validation.POSITIVE_INT,
        "seed": validation.SEED,
        "late": validation.NON_NEGATIVE_INT,
      },
    )
    press = None if args.press_late is None else tuple(args.press_late)
    r = evaluate_leftovers(
      args.run_dir, args.episodes, args.kind, args.seed, args.late, press, args.at_centroid
    )
  except (FileNotFoundError, ValueError) as e:
    print(f"wipe_leftovers: error: {e}", file=sys.stderr)
    return 2
  print(format_table(r))
  if args.json:
    with open(args.json, "w") as f:
      json.dump(r, f, indent=1)
  return 0


if __name__ == "__main__":
  sys.exit(main())

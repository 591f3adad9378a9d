"""Writing a trained policy and its task's metadata for the numpy runtime (``impjax.runtime``).

The format (``policy.npz`` + ``meta.json``, ``format_version``) is described in
``impjax/runtime/format.py`` and docs/deploy.md. Observations are not normalised in impjax
(``observation.normalisation`` is null); the field is there so a later version can add it.
"""

from __future__ import annotations

import dataclasses
import datetime
from collections.abc import Mapping
from typing import Any

import numpy as np

from impjax.runtime import format as fmt
from impjax.runtime import observation

SUPPORTED_TASKS = tuple(sorted(observation.TASK_OBS))


def policy_weights(policy_params: Mapping[str, Any]) -> dict[str, np.ndarray]:
  """Flax policy params (``HybridPolicyModule``) -> ``{"task/kernel_0": ..., ...}``."""
  tree = policy_params.get("params", policy_params)
  out = {}
  for head in ("task", "param"):
    for name, value in tree[head].items():
      out[f"{head}/{name}"] = np.asarray(value, np.float32)
  return out


def task_constants(task: str) -> dict[str, float]:
  """Constants of the task's observation that live in its env module (the Door latch)."""
  if task == "door":
    from envs_mjx import door

    return {"latch_release": float(door.LATCH_RELEASE), "latch_catch": float(door.LATCH_CATCH)}
  return {}


def build_meta(
  task: str,
  config: Any,
  *,
  param_size: int,
  hidden_layer_sizes: tuple[int, ...],
  source: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
  """meta.json's content for task ``task`` with TaskConfig ``config`` (see docs/deploy.md)."""
  import impjax
  from envs_mjx import base, panda
  from impjax.methods import get_method
  from impjax.primitives import POSITION_PARAM_DIM

  if task not in SUPPORTED_TASKS:
    raise ValueError(f"the runtime supports tasks {', '.join(SUPPORTED_TASKS)}, not {task!r}")
  layout = observation.ROBOT_LAYOUT + observation.TASK_LAYOUTS[task]
  return {
    "task": task,
    "method": config.method,
    "method_flags": dataclasses.asdict(get_method(config.method)),
    "skills": list(config.skills),
    "param_size": int(param_size),
    "position_param_dim": list(POSITION_PARAM_DIM),
    "observation": {
      "size": observation.observation_size(task),
      "layout": [[name, n] for name, n in layout],
      "normalisation": None,
      "object_inputs": {k: list(v) for k, v in observation.TASK_INPUTS[task].items()},
    },
    "network": {
      "hidden_layer_sizes": list(hidden_layer_sizes),
      "activation": "relu",
      "logit_limit": 10.0,
      "deterministic": "argmax primitive logits, tanh(mean) parameters",
    },
    "controller": dataclasses.asdict(config.controller),
    "primitives": dataclasses.asdict(config.primitives),
    # "table": the primitives' positions are relative to a table top at 0.80 m (table_z moves
    # them); "world": fixed. Exports without the key were trained in the world frame.
    "primitive_frame": config.primitive_frame,
    "nominal_table_z": float(base.NOMINAL_TABLE_Z),
    "timing": {"control_dt": config.control_dt, "sim_dt": config.sim_dt, "horizon": config.horizon},
    "robot": {
      "finger_open": float(panda.FINGER_OPEN),
      "gripper_speed": float(config.gripper_speed),
      "home_qpos": [float(q) for q in panda.HOME_QPOS],
      "torque_limit": [float(t) for t in panda.TORQUE_LIMIT],
    },
    "task_constants": task_constants(task),
    "units": {
      "stiffness": "1/s^2, mass-normalised (physical = task-space inertia @ K)",
      "damping": "1/s, D = 2 damping_ratio sqrt(K)",
      "positions": "m, world frame of training (z up, table top at table_z)",
      "angles": "rad",
      "energy": "J per control step, sum_j |tau_j qd_j| dt",
    },
    "source": {
      **dict(source or {}),
      "impjax_version": impjax.__version__,
      "exported_at": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
    },
  }


def export_policy(
  out: str,
  task: str,
  config: Any,
  policy_params: Mapping[str, Any],
  source: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
  """Writes ``out/policy.npz`` and ``out/meta.json``; returns the metadata."""
  weights = policy_weights(policy_params)
  n_hidden = sum(1 for k in weights if k.startswith("task/kernel_")) - 1
  hidden = tuple(int(weights[f"task/kernel_{i}"].shape[-1]) for i in range(n_hidden))
  param_size = int(weights[f"param/bias_{n_hidden}"].shape[-1]) // 2
  meta = build_meta(task, config, param_size=param_size, hidden_layer_sizes=hidden, source=source)
  obs_in = int(weights["task/kernel_0"].shape[1])
  if obs_in != meta["observation"]["size"]:
    raise ValueError(
      f"policy takes {obs_in} inputs; the {task} observation has {meta['observation']['size']}"
    )
  fmt.write(out, meta, weights)
  return meta


def export_run(run_dir: str, out: str, kind: str = "params") -> dict[str, Any]:
  """Exports the latest ``kind`` ('params' or 'best') parameters of a run folder."""
  from impjax import checkpoint

  cfg, _ = checkpoint.check_run(run_dir, kind)  # one-line errors before any env is built
  if cfg["task"] not in SUPPORTED_TASKS:
    raise ValueError(
      f"{run_dir} is a {cfg['task']!r} run; the runtime supports {', '.join(SUPPORTED_TASKS)}"
    )
  run = checkpoint.load_params(run_dir, kind)
  source = {
    "run_dir": run_dir,
    "params_kind": kind,
    "params_epoch": run.step,
    "seed": cfg.get("seed"),
  }
  meta = export_policy(out, cfg["task"], run.env.config, run.params.policy, source)
  if meta["observation"]["size"] != run.env.observation_size:
    raise ValueError(
      f"the env's observation has {run.env.observation_size} entries; the runtime's layout "
      f"{meta['observation']['size']}"
    )
  return meta

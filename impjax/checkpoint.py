"""Run folders: config, metrics, orbax checkpoints, and loading a trained policy back.

Layout of a run folder::

  config.json          task, method, preset, env overrides, SAC config, seed, num_envs
  metrics.jsonl        one JSON object per epoch (and per eval)
  tb/                  TensorBoard event files
  checkpoints/<epoch>/ full training state (resume); the last ``KEEP`` are kept
  params/<epoch>/      agent parameters only (eval, render)
"""

from __future__ import annotations

import json
import os
import shutil
from typing import Any, NamedTuple

import jax
import numpy as np
import orbax.checkpoint as ocp

KEEP = 2


def _steps(folder: str) -> list[int]:
  if not os.path.isdir(folder):
    return []
  return sorted(int(n) for n in os.listdir(folder) if n.isdigit())


def latest_step(run_dir: str, kind: str = "checkpoints") -> int | None:
  steps = _steps(os.path.join(run_dir, kind))
  return steps[-1] if steps else None


def save_tree(run_dir: str, kind: str, step: int, tree: Any, keep: int = KEEP) -> str:
  """Saves ``tree`` under ``run_dir/kind/step`` atomically; prunes all but the last ``keep``."""
  folder = os.path.abspath(os.path.join(run_dir, kind))
  os.makedirs(folder, exist_ok=True)
  path = os.path.join(folder, str(step))
  if os.path.exists(path):
    shutil.rmtree(path)
  checkpointer = ocp.StandardCheckpointer()
  checkpointer.save(path, _fill_empty(jax.device_get(tree)))
  checkpointer.wait_until_finished()
  for old in _steps(folder)[:-keep]:
    shutil.rmtree(os.path.join(folder, str(old)), ignore_errors=True)
  return path


def restore_tree(run_dir: str, kind: str, step: int, like: Any) -> Any:
  """Restores the tree saved at ``step`` with the structure, shapes and dtypes of ``like``."""
  path = os.path.abspath(os.path.join(run_dir, kind, str(step)))
  like = jax.device_get(like)
  target = jax.tree.map(ocp.utils.to_shape_dtype_struct, _fill_empty(like))
  restored = ocp.StandardCheckpointer().restore(path, target)
  # Zero-size leaves (e.g. MJX's empty actuator-activation arrays) were stored as placeholders.
  return jax.tree.map(lambda r, x: r if np.size(x) else np.asarray(x), restored, like)


def _fill_empty(tree: Any) -> Any:
  """Orbax refuses zero-size arrays: store a one-element placeholder of the same dtype."""
  return jax.tree.map(lambda x: np.zeros((1,), np.asarray(x).dtype) if np.size(x) == 0 else x, tree)


def write_config(run_dir: str, config: dict) -> None:
  os.makedirs(run_dir, exist_ok=True)
  with open(os.path.join(run_dir, "config.json"), "w") as f:
    json.dump(config, f, indent=2, default=str)


def read_config(run_dir: str) -> dict:
  """The run's config.json; FileNotFoundError / ValueError with one-line messages."""
  if not os.path.isdir(run_dir):
    raise FileNotFoundError(f"no run folder {run_dir}")
  path = os.path.join(run_dir, "config.json")
  if not os.path.exists(path):
    raise FileNotFoundError(f"{run_dir} is not a run folder (no config.json); train one first")
  try:
    with open(path) as f:
      config = json.load(f)
  except (json.JSONDecodeError, UnicodeDecodeError) as e:
    raise ValueError(f"{path} is not valid JSON ({e}); the run folder is damaged") from None
  if not isinstance(config, dict):
    raise ValueError(f"{path} holds no run configuration; the run folder is damaged")
  return config


def check_run(run_dir: str, kind: str = "params") -> tuple[dict, int]:
  """(config, latest ``kind`` step) of a run folder with saved parameters, checked before any
  env is built: a folder that is not a run, or a run without parameters, says so in one line."""
  config = read_config(run_dir)
  for key in ("task", "method", "sac"):
    if key not in config:
      raise ValueError(f"{run_dir}/config.json lacks {key!r}: not a run made by impjax train")
  step = latest_step(run_dir, kind)
  if step is None:
    what = "best parameters" if kind == "best" else "saved parameters"
    raise FileNotFoundError(
      f"{run_dir} has no {what} yet ({kind}/ is empty): train it longer"
      + (", or evaluate without --best" if kind == "best" else "")
    )
  return config, step


class RunParams(NamedTuple):
  env: Any
  networks: Any
  params: Any
  step: int
  config: dict


def load_params(run_dir: str, kind: str = "params") -> RunParams:
  """The env, networks and latest ``kind`` parameters ('params' or 'best') of a run folder."""
  import envs_mjx
  from impjax.agents import config as sac_config
  from impjax.agents import train as sac_train

  cfg, step = check_run(run_dir, kind)
  env = envs_mjx.make(cfg["task"], method=cfg["method"], **cfg.get("env_overrides", {}))
  sac = sac_config.SACConfig(**_tuples(cfg["sac"]))
  networks = sac_train.make_networks(env, sac)
  like = sac_train.init_learner(networks, sac, jax.random.PRNGKey(0), None).agent_params()
  return RunParams(env, networks, restore_tree(run_dir, kind, step, like), step, cfg)


def load_policy(run_dir: str, deterministic: bool = True, kind: str = "params"):
  """(env, policy(obs, key) -> action, config) from a run folder's latest parameters."""
  from impjax.agents import train as sac_train

  run = load_params(run_dir, kind)
  make_policy = sac_train.make_policy_factory(run.networks)
  return run.env, make_policy(run.params, deterministic=deterministic), run.config


def _tuples(d: dict) -> dict:
  """JSON turns tuples into lists; dataclass fields here want tuples."""
  return {k: tuple(v) if isinstance(v, list) else v for k, v in d.items()}

"""Run folders: config, metrics, orbax checkpoints, and loading a trained policy back.

Layout of a run folder::

  config.json          task, method, preset, env overrides, SAC config, seed, num_envs
  metrics.jsonl        one JSON object per epoch (and per eval)
  tb/                  TensorBoard event files
  checkpoints/<epoch>/ full training state (resume); the last ``KEEP`` are kept
  params/<epoch>/      agent parameters only (eval, render); a committed record's holds the
                       policy and temperatures alone (`save_policy_params`), no critics
"""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import sys
import zlib
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import numpy as np
import orbax.checkpoint as ocp

from impjax.validation import frozen

KEEP = 2
# `impjax train --keep-params-every-steps`: params kept for good, beside the last KEEP of params/.
SNAPSHOTS = "snapshots"


def _steps(folder: str) -> list[int]:
  if not os.path.isdir(folder):
    return []
  return sorted(int(n) for n in os.listdir(folder) if n.isdigit())


def latest_step(run_dir: str, kind: str = "checkpoints") -> int | None:
  steps = _steps(os.path.join(run_dir, kind))
  return steps[-1] if steps else None


class CheckpointWriteError(OSError):
  """A checkpoint could not be written (disk full, permissions, ...); older ones are intact."""


class CheckpointReadError(ValueError):
  """A checkpoint is truncated, corrupted or does not fit the tree it is restored into."""


MANIFEST = "impjax_manifest.json"
# Names of unfinished saves: a process killed mid-save leaves one behind; the next save removes
# it, and `_steps` never lists it.
_PARTIAL = (".partial-", ".old-")


def save_tree(run_dir: str, kind: str, step: int, tree: Any, keep: int = KEEP) -> str:
  """Saves ``tree`` under ``run_dir/kind/step`` atomically; prunes all but the last ``keep``.

  The tree is written to a hidden folder beside the final one, with a manifest of every file's
  size and CRC, then renamed into place: a crash or a full disk mid-save leaves the earlier
  checkpoints as they were, and a checkpoint folder that exists is complete. Failures raise
  `CheckpointWriteError` (an OSError) after removing the partial folder.
  """
  folder = os.path.abspath(os.path.join(run_dir, kind))
  os.makedirs(folder, exist_ok=True)
  _remove_partials(folder)
  path = os.path.join(folder, str(step))
  tmp = os.path.join(folder, f".partial-{step}-{os.getpid()}")
  try:
    _write(tmp, _fill_empty(jax.device_get(tree)))
    _write_manifest(tmp)
    if os.path.exists(path):  # re-saving a step (a resumed run reaching it again)
      old = os.path.join(folder, f".old-{step}-{os.getpid()}")
      os.replace(path, old)
      os.replace(tmp, path)
      shutil.rmtree(old, ignore_errors=True)
    else:
      os.replace(tmp, path)
  except Exception as e:
    shutil.rmtree(tmp, ignore_errors=True)
    why = e.strerror if isinstance(e, OSError) and e.strerror else str(e).splitlines()[0]
    err = CheckpointWriteError(getattr(e, "errno", None), f"could not write {path}: {why}")
    raise err from e
  for old in _steps(folder)[:-keep]:
    shutil.rmtree(os.path.join(folder, str(old)), ignore_errors=True)
  return path


def _write(path: str, tree: Any) -> None:
  """The writer (orbax); tests replace it to simulate a full disk."""
  checkpointer = ocp.StandardCheckpointer()
  checkpointer.save(path, tree)
  checkpointer.wait_until_finished()


def _remove_partials(folder: str) -> None:
  for name in os.listdir(folder):
    if name.startswith(_PARTIAL) or "orbax-checkpoint-tmp" in name:
      shutil.rmtree(os.path.join(folder, name), ignore_errors=True)


def _files(path: str) -> list[str]:
  out = []
  for root, _, names in os.walk(path):
    out += [os.path.relpath(os.path.join(root, n), path) for n in names if n != MANIFEST]
  return sorted(out)


def _crc(path: str) -> int:
  crc = 0
  with open(path, "rb") as f:
    while chunk := f.read(1 << 22):
      crc = zlib.crc32(chunk, crc)
  return crc


def _write_manifest(path: str) -> None:
  files = {
    n: [os.path.getsize(os.path.join(path, n)), _crc(os.path.join(path, n))] for n in _files(path)
  }
  with open(os.path.join(path, MANIFEST), "w") as f:
    json.dump(files, f)


def verify(path: str) -> None:
  """Raises `CheckpointReadError` if a file of the checkpoint at ``path`` is missing,
  truncated or changed since it was saved (checkpoints older than the manifest: not checked)."""
  manifest = os.path.join(path, MANIFEST)
  if not os.path.exists(manifest):
    return
  try:
    with open(manifest) as f:
      files = json.load(f)
  except (OSError, ValueError) as e:
    raise CheckpointReadError(f"{path}: unreadable manifest ({e})") from None
  for name, (size, crc) in files.items():
    full = os.path.join(path, name)
    if not os.path.exists(full):
      raise CheckpointReadError(f"{path}: {name} is missing")
    if os.path.getsize(full) != size:
      raise CheckpointReadError(
        f"{path}: {name} is truncated ({os.path.getsize(full)} of {size} bytes)"
      )
    if _crc(full) != crc:
      raise CheckpointReadError(f"{path}: {name} is corrupted (checksum mismatch)")


def restore_tree(
  run_dir: str, kind: str, step: int, like: Any, optional: tuple[str, ...] = ()
) -> Any:
  """Restores the tree saved at ``step`` with the structure, shapes and dtypes of ``like``.

  ``optional`` names top-level fields of the dataclass ``like`` that a checkpoint may lack
  (a record saved by `save_policy_params` has no critics): those come back as None.
  """
  path = os.path.abspath(os.path.join(run_dir, kind, str(step)))
  verify(path)
  saved = _saved_top_level_keys(path) if optional else None
  missing = [k for k in optional if saved is not None and k not in saved]
  if missing:
    kept = {
      f.name: getattr(like, f.name) for f in dataclasses.fields(like) if f.name not in missing
    }
    restored = _restore(path, kept)
    return like.replace(**restored, **dict.fromkeys(missing))
  return _restore(path, like)


def _restore(path: str, like: Any) -> Any:
  like = jax.device_get(like)
  target = jax.tree.map(ocp.utils.to_shape_dtype_struct, _fill_empty(like))
  try:
    restored = ocp.StandardCheckpointer().restore(path, target)
  except Exception as e:  # orbax/tensorstore raise many types for a damaged folder
    raise CheckpointReadError(f"{path}: {str(e).splitlines()[0][:200]}") from e
  # Zero-size leaves (e.g. MJX's empty actuator-activation arrays) were stored as placeholders.
  return jax.tree.map(lambda r, x: r if np.size(x) else np.asarray(x), restored, like)


def _saved_top_level_keys(path: str) -> set[str] | None:
  """The top-level keys of the tree saved at ``path`` from orbax's metadata (no array is
  read); None where it cannot be read, so that the restore itself reports the damage."""
  try:
    return set(ocp.StandardCheckpointer().metadata(path).item_metadata.tree)
  except Exception:  # as in _restore: many error types for a damaged folder
    return None


def save_policy_params(run_dir: str, step: int, policy: Any, log_alpha: Any) -> str:
  """``run_dir/params/step`` with a policy and its temperatures, no critics.

  Acting (eval, render, export, the deploy check) reads only these: 1.6 of a Door run's 2.9 MB.
  The learning suite's committed records are saved this way; `load_params` reads both kinds.
  """
  return save_tree(run_dir, "params", step, {"policy": policy, "log_alpha": log_alpha})


def restore_latest(
  run_dir: str,
  kind: str,
  like: Any,
  on_skip: Callable[[int, Exception], None] | None = None,
  optional: tuple[str, ...] = (),
) -> tuple[int, Any]:
  """(step, tree) of the newest readable ``kind`` checkpoint; a damaged one is reported to
  ``on_skip(step, error)`` and the one before it tried. Raises `CheckpointReadError` if none
  is readable, FileNotFoundError if there is none."""
  steps = _steps(os.path.join(run_dir, kind))
  if not steps:
    raise FileNotFoundError(f"{run_dir} has no {kind}/ checkpoint")
  errors = []
  for step in reversed(steps):
    try:
      return step, restore_tree(run_dir, kind, step, like, optional)
    except CheckpointReadError as e:
      errors.append(f"{step}: {e}")
      if on_skip is not None:
        on_skip(step, e)
  raise CheckpointReadError(f"{run_dir}: no readable {kind}/ checkpoint ({'; '.join(errors)})")


def warn_skipped(step: int, error: Exception) -> None:
  """The `restore_latest` report: one line on stderr."""
  print(f"impjax: warning: skipping damaged checkpoint {step} ({error})", file=sys.stderr)


def _fill_empty(tree: Any) -> Any:
  """Orbax refuses zero-size arrays: store a one-element placeholder of the same dtype."""
  return jax.tree.map(lambda x: np.zeros((1,), np.asarray(x).dtype) if np.size(x) == 0 else x, tree)


def write_json(path: str, obj: Any, **dump_kwargs: Any) -> None:
  """``json.dump(obj)`` into ``path``, written beside and then renamed: a kill mid-write leaves
  the old file, never half of one."""
  with open(path + ".tmp", "w") as f:
    json.dump(obj, f, **dump_kwargs)
  os.replace(path + ".tmp", path)


def write_config(run_dir: str, config: dict) -> None:
  os.makedirs(run_dir, exist_ok=True)
  write_json(os.path.join(run_dir, "config.json"), config, indent=2, default=str)


def read_config(run_dir: str) -> dict:
  """The run's config.json; FileNotFoundError / ValueError with one-line messages."""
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


def snapshot_due(last_kept_env_steps: int | None, env_steps: int, every: int) -> bool:
  """Whether the params saved at ``env_steps`` are the first past a multiple of ``every`` since
  the last kept snapshot (at ``last_kept_env_steps``; None: none kept yet)."""
  return env_steps // every > (last_kept_env_steps or 0) // every


SNAPSHOT_ENV_STEPS = "env_steps.json"  # beside the snapshots: {epoch: env steps}


def snapshot_env_steps(run_dir: str) -> dict[int, int]:
  """The env steps of each kept snapshot (epochs count from the prefill, so epoch times the
  epoch's env steps is not the count)."""
  path = os.path.join(run_dir, SNAPSHOTS, SNAPSHOT_ENV_STEPS)
  if not os.path.exists(path):
    return {}
  with open(path) as f:
    return {int(k): int(v) for k, v in json.load(f).items()}


def save_snapshot(run_dir: str, epoch: int, env_steps: int, tree: Any, every: int) -> bool:
  """Keeps ``tree`` in ``run_dir/snapshots/epoch`` if it is the first save past a multiple of
  ``every`` env steps since the last one kept (`snapshot_due`); returns whether it did."""
  kept = snapshot_env_steps(run_dir)
  if not snapshot_due(kept[max(kept)] if kept else None, env_steps, every):
    return False
  save_tree(run_dir, SNAPSHOTS, epoch, tree, keep=sys.maxsize)
  kept[epoch] = env_steps
  path = os.path.join(run_dir, SNAPSHOTS, SNAPSHOT_ENV_STEPS)
  write_json(path, {str(k): v for k, v in sorted(kept.items())})
  return True


def kept_epochs(run_dir: str) -> list[int]:
  """Every epoch whose parameters the run folder holds (params/ and snapshots/)."""
  return sorted(
    {*_steps(os.path.join(run_dir, "params")), *_steps(os.path.join(run_dir, SNAPSHOTS))}
  )


def epoch_kind(run_dir: str, epoch: int) -> str:
  """The folder ('params' or 'snapshots') that holds the parameters of ``epoch``; a
  FileNotFoundError that lists the epochs there are otherwise."""
  for kind in ("params", SNAPSHOTS):
    if epoch in _steps(os.path.join(run_dir, kind)):
      return kind
  there = kept_epochs(run_dir)
  listed = ", ".join(map(str, there)) if there else "none"
  raise FileNotFoundError(
    f"{run_dir} has no parameters of epoch {epoch} (params/ and {SNAPSHOTS}/ hold: {listed}); "
    "train with --keep-params-every-steps to keep more of them"
  )


def check_run(run_dir: str, kind: str = "params") -> tuple[dict, int]:
  """(config, latest ``kind`` step) of a run folder with saved parameters, checked before any
  env is built: a folder that is not a run, or a run without parameters, says so in one line."""
  if not os.path.isdir(run_dir):
    raise FileNotFoundError(f"no run folder {run_dir}")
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


def load_params(run_dir: str, kind: str = "params", epoch: int | None = None) -> RunParams:
  """The env, networks and latest ``kind`` parameters ('params', 'best' or 'snapshots') of a
  run folder; with ``epoch``, those of that epoch (`epoch_kind` says which folder has them)."""
  import envs_mjx
  from impjax.agents import train as sac_train

  cfg, step = check_run(run_dir, kind)
  env = envs_mjx.make(cfg["task"], method=cfg["method"], **recorded_env_overrides(cfg))
  sac = recorded_sac_config(cfg)
  networks = sac_train.make_networks(env, sac)
  like = sac_train.init_learner(networks, sac, jax.random.PRNGKey(0), None).agent_params()
  # A record saved by save_policy_params has no critics: its q and target_q come back None.
  optional = ("q", "target_q")
  if epoch is None:
    step, params = restore_latest(run_dir, kind, like, on_skip=warn_skipped, optional=optional)
  else:
    step, params = epoch, restore_tree(run_dir, kind, epoch, like, optional)
  return RunParams(env, networks, params, step, cfg)


def load_policy(run_dir: str, deterministic: bool = True, kind: str = "params"):
  """(env, policy(obs, key) -> action, config) from a run folder's latest parameters."""
  from impjax.agents import train as sac_train

  run = load_params(run_dir, kind)
  make_policy = sac_train.make_policy_factory(run.networks)
  return run.env, make_policy(run.params, deterministic=deterministic), run.config


# The env settings every new run records in config.json, asked for or not (so that a later
# default cannot change what a run's policy means or the reward it resumes with), each with the
# value the runs from before it was recorded trained with: the "world" frame before the primitive
# frame existed; Lift's grasp range MAPLE's (`lift.MAPLE_GRASP_BOUNDS`; the other tasks' ranges
# never changed, so their older records are not compared on it: `LEGACY_LIFT_ONLY`); the bonus at
# w = 0.1 on the primitives a keypoint scores, none on the others, before the coupling was
# recorded (session 17, 2026-12-18); MAPLE's whole keypoint box before its scale and decay
# (session 19); the bonus, not the tax, before the tax became the default (session 33), and a
# tax's weight, where a record asked for the tax without one, its coupling_weight (None).
LEGACY_LIFT_ONLY = object()
LEGACY_ENV_VALUES: dict[str, Any] = {
  "primitive_frame": "world",
  "grasp_push_xyz_bounds": LEGACY_LIFT_ONLY,
  "coupling_weight": 0.1,
  "couple_unscored": False,
  "coupling_box_scale": 1.0,
  "coupling_box_decay": None,
  "coupling_tax": False,
  "coupling_tax_weight": None,
}
RECORDED_ENV_KEYS = tuple(LEGACY_ENV_VALUES)


def legacy_env_values(task: str) -> dict[str, Any]:
  """The recorded env settings' values for `task`'s runs from before each was recorded (none
  for the toy, which has no table, frame or coupling)."""
  import envs_mjx
  from envs_mjx import lift

  if task not in envs_mjx.names():
    return {}
  values = {k: v for k, v in LEGACY_ENV_VALUES.items() if v is not LEGACY_LIFT_ONLY}
  if task == "lift":
    values["grasp_push_xyz_bounds"] = [list(b) for b in lift.MAPLE_GRASP_BOUNDS]
  return values


def recorded_env_overrides(cfg: dict) -> dict:
  """The env overrides of a run folder's config.json, with the primitive frame, grasp range
  and stiffness coupling it trained with (`RECORDED_ENV_KEYS`): what it records, else the
  values of the runs from before it recorded them (`legacy_env_values`), so that they resume
  and evaluate with those."""
  overrides = dict(cfg.get("env_overrides", {}))
  for key, value in legacy_env_values(cfg.get("task")).items():
    overrides.setdefault(key, value)
  return overrides


def recorded_sac_config(cfg: dict) -> Any:
  """The SAC config a run folder's config.json recorded (`cfg["sac"]`), as a SACConfig.

  A run resumes and evaluates with the settings it was trained with, even if its preset's
  defaults changed since; fields added to SACConfig later take their defaults.
  """
  from impjax.agents import config as sac_config

  fields = {f.name for f in dataclasses.fields(sac_config.SACConfig)}
  unknown = sorted(set(cfg["sac"]) - fields)
  if unknown:
    raise ValueError(
      f"config.json's SAC settings {', '.join(unknown)} are not SACConfig fields of this "
      "impjax version: resume or evaluate the run with the version that trained it"
    )
  return sac_config.SACConfig(**{k: frozen(x) for k, x in cfg["sac"].items()})

"""A training run in a run folder (the library side of ``impjax train``; `impjax.suite` uses it
too): the run's configs and device checks, then `train_run`, which trains with the folder's
config.json, metrics log, progress bar, checkpoints, best params and resume.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import os
import sys
import time
from typing import Any

from impjax import validation as v
from impjax.run_logging import (
  BestEval,
  LazyRunLogger,
  best_success,
  logged_rows,
  supersede_rows,
  walltime_at,
)


def _error(msg: str) -> int:
  print(f"impjax train: error: {msg}", file=sys.stderr)
  return 2


def uncached_compile_note(env_config: Any) -> str | None:
  """What the compile cache cannot save for this env, for the run's log (None: nothing).

  JAX does not write a persistent-cache entry for a program with host callbacks
  (`jax._src.compiler._cache_write`), and the "c" backend's physics is host callbacks, so a run
  on it compiles its init, prefill, epoch and eval programs again at every start and resume
  while the start-up line still says "cache on".
  """
  if getattr(env_config, "backend", "mjx") != "c":
    return None
  return (
    "backend=c: programs that call MuJoCo C (host callbacks) are not kept in JAX's compile "
    "cache, so every start and resume compiles the prefill, training epoch and eval again "
    "(about 5 min on a 2-core CPU for Cleanup)"
  )


def with_recorded_defaults(overrides: dict, env_config: Any) -> dict:
  """A new run's env overrides plus today's defaults of the settings every run records
  (`checkpoint.RECORDED_ENV_KEYS`: the primitive frame, the grasp range, the stiffness
  coupling), so that a later default cannot change what the run's policy means or the reward
  it resumes with."""
  from impjax import checkpoint

  overrides = dict(overrides)
  if hasattr(env_config, "primitive_frame"):  # the table-top tasks (not the toy)
    for key in checkpoint.RECORDED_ENV_KEYS:
      # The grasp range is the primitives' setting; the others are the task's.
      owner = env_config if hasattr(env_config, key) else env_config.primitives
      value = getattr(owner, key)
      overrides.setdefault(
        key, [list(b) for b in value] if key == "grasp_push_xyz_bounds" else value
      )
  return overrides


def build_configs(run_cfg: dict) -> tuple[Any, Any]:
  """(TaskConfig, SACConfig) of a run's settings, checked; builds no env and starts no JAX."""
  import envs_mjx
  from impjax.agents import config as sac_config

  if "method" in run_cfg["env_overrides"]:
    raise ValueError("--env method=... is not an env option here: use --method")
  asked = run_cfg["env_overrides"]
  if (
    "sac" not in run_cfg
    and asked.get("coupling_tax") is False
    and (asked.get("coupling_tax_weight") is not None)
  ):
    # A new run's own request (a recorded run holds both: every run records the weight).
    raise ValueError(
      "--env coupling_tax_weight is the tax's weight, and --env coupling_tax=false turns the tax "
      "off (the bonus then uses coupling_weight): drop one of them"
    )
  if run_cfg["preset"] != "auto" and run_cfg["preset"] not in sac_config.PRESETS:
    # Before the env: the cheaper message first.
    raise ValueError(
      f"unknown SAC preset {run_cfg['preset']!r}; valid: auto, {', '.join(sac_config.PRESETS)}"
    )
  env_cfg = envs_mjx.default_config(
    run_cfg["task"], method=run_cfg["method"], **run_cfg["env_overrides"]
  )
  if "sac" in run_cfg:
    # A recorded run (--resume): the SAC settings it was trained with, not today's preset.
    from impjax import checkpoint

    return env_cfg, checkpoint.recorded_sac_config(run_cfg)
  sac = sac_config.get_config(run_cfg["preset"], **run_cfg["sac_overrides"])
  if "prefill_env_steps" not in run_cfg["sac_overrides"]:
    # A short run should not spend its whole budget prefilling: cap it at a tenth.
    sac = sac.replace(prefill_env_steps=min(sac.prefill_env_steps, run_cfg["env_steps"] // 10))
  if run_cfg.get("eval_every_steps"):  # --eval-every-steps sets the preset's cadence
    sac = sac.replace(eval_every_env_steps=run_cfg["eval_every_steps"])
  return env_cfg, sac


def check_devices(num_envs: int, sac: Any, device_count: int) -> None:
  """Envs, batch and replay are split over devices: each must split evenly (before any work)."""
  v.check_divisible(
    {
      "--num-envs": num_envs,
      "batch_size": sac.batch_size,
      "replay_capacity": sac.replay_capacity,
    },
    device_count,
  )
  if sac.replay_capacity < num_envs:
    raise ValueError(
      f"replay_capacity={sac.replay_capacity} is below --num-envs {num_envs}; raise it"
    )


def init_source(run_dir: str, epoch: int | None, run_cfg: dict) -> dict:
  """The ``init_from`` record of a new run warm-started from the parameters of the run folder
  ``run_dir`` (its latest, or those of ``epoch``), checked before any env is built: the source
  must be a run of the same task and method. Records the source's env steps at that epoch, so
  that the new run's curve can be read as a continuation."""
  from impjax import checkpoint

  cfg, latest = checkpoint.check_run(run_dir)
  if epoch is not None:
    checkpoint.epoch_kind(run_dir, epoch)  # an epoch not kept: the ones there are, listed
  for key in ("task", "method"):
    if cfg[key] != run_cfg[key]:
      raise ValueError(
        f"--init-from {run_dir} is a run of --{key} {cfg[key]}, this run's --{key} is "
        f"{run_cfg[key]}: warm-start from a run of the same task and method"
      )
  step = latest if epoch is None else epoch
  rows = [r for r in logged_rows(run_dir) if r.get("training/epoch") == step]
  return {
    "run": os.path.abspath(run_dir),
    "epoch": step,
    "env_steps": rows[-1].get("env_steps") if rows else None,
  }


def load_init_params(init_from: dict, env: Any, sac: Any) -> Any:
  """The agent parameters (policy, critics, target critics, temperatures) a warm-started run
  begins with, checked against the networks this run builds: a source with other observation
  or action sizes or other hidden layers is refused with the first parameter that differs."""
  import jax

  from impjax import checkpoint
  from impjax.agents import train as sac_train

  src, epoch = init_from["run"], init_from["epoch"]
  params = checkpoint.load_params(src, checkpoint.epoch_kind(src, epoch), epoch).params
  if params.q is None or params.target_q is None:
    raise ValueError(
      f"--init-from {src}: its epoch {epoch} holds a policy without critics (an export); "
      "warm-start from a training run's params/"
    )
  networks = sac_train.make_networks(env, sac)
  like = jax.eval_shape(
    lambda: sac_train.init_learner(networks, sac, jax.random.PRNGKey(0)).agent_params()
  )
  theirs = jax.tree_util.tree_flatten_with_path(params)[0]
  ours = jax.tree_util.tree_flatten_with_path(like)[0]
  for (path_t, a), (path_o, b) in zip(theirs, ours, strict=False):
    if path_t != path_o or a.shape != b.shape:
      raise ValueError(
        f"--init-from {src}: its networks differ from this run's at "
        f"{jax.tree_util.keystr(path_o)} (theirs {jax.tree_util.keystr(path_t)} "
        f"{tuple(a.shape)}, this run's {tuple(b.shape)}): give the same --sac "
        "*_hidden_layer_sizes and env options that change the observation"
      )
  if len(theirs) != len(ours):
    raise ValueError(
      f"--init-from {src}: its networks have {len(theirs)} parameter arrays, this run's "
      f"{len(ours)}: give the same --sac *_hidden_layer_sizes and q_layer_norm"
    )
  return params


def warm_start_params(run_cfg: dict, env: Any, sac: Any) -> Any:
  """A new run's starting parameters: those of its ``init_from`` source (`load_init_params`),
  with a note when the entropy schedule will run again over them; None for a fresh start (a
  resumed run's checkpoint supersedes its ``init_from``: train_run asks for new runs only)."""
  if not run_cfg.get("init_from"):
    return None
  params = load_init_params(run_cfg["init_from"], env, sac)
  if sac.entropy_schedule_env_steps > 0:
    print(
      f"note: warm-started from {run_cfg['init_from']['run']}; the entropy schedule starts "
      f"again (its initial targets for {sac.entropy_schedule_env_steps:,} env steps): "
      "--sac entropy_schedule_env_steps=0 trains at the final targets from the start",
      flush=True,
    )
  return params


def _curve_eval_fn(
  env: Any, sac: Any, run_cfg: dict, stop_at_success: float | None, stop_confirm_evals: int
) -> Any:
  """The run's curve eval: ``eval_envs`` deterministic episodes from resets of its own seed,
  with the fresh evals that confirm a stop (`with_stop_confirmation`)."""
  from impjax.agents import train as sac_train
  from impjax.metrics import with_stop_confirmation

  eval_fn = sac_train.make_eval_fn(
    env,
    sac,
    num_envs=run_cfg["eval_envs"],
    num_control_steps=env.episode_control_steps,
    seed=run_cfg["seed"] + 10_000,
  )
  return with_stop_confirmation(eval_fn, stop_at_success, stop_confirm_evals)


_RUNS_STARTED: list[str] = []  # train_run calls of this process so far (start-up timing)


def train_run(
  run_cfg: dict,
  out: str,
  *,
  resume: bool,
  progress: bool,
  stop_at_success: float | None = None,
  stop_patience: int = 1,
  stop_confirm_evals: int = 0,
  time_limit_s: float | None = None,
  profile_dir: str | None = None,
  profile_trace_epochs: int = 2,
  keep_params_every_steps: int | None = None,
) -> int:
  """Trains the run ``run_cfg`` into ``out`` (``resume``: from its latest checkpoint); returns
  the verb's exit status (0 done, 1 stopped with the reason on stderr, 2 bad input, 130
  interrupted). ``keep_params_every_steps``: also keep, in ``out/snapshots/``, the params saved
  first past each multiple of that many env steps (params/ keeps only the last two)."""
  import jax

  import envs_mjx
  import impjax
  from impjax import checkpoint
  from impjax.agents import config as sac_config
  from impjax.agents import train as sac_train
  from impjax.metrics import success_stop
  from impjax.startup import StartupTimer

  # The process's start counts for its first run only (the suite trains several in one process).
  startup = StartupTimer(None if _RUNS_STARTED else impjax.START_TIME)
  _RUNS_STARTED.append(out)
  if resume and checkpoint.latest_step(out) is None:
    return _error(f"{out} has no checkpoint to resume from")
  startup.enter("build")
  if resume:  # the env it trained in (config.json's overrides and primitive frame)
    run_cfg = {**run_cfg, "env_overrides": checkpoint.recorded_env_overrides(run_cfg)}
  env = envs_mjx.make(run_cfg["task"], method=run_cfg["method"], **run_cfg["env_overrides"])
  _, sac = build_configs(run_cfg)
  if note := uncached_compile_note(env.config):
    print(note, flush=True)
  init_params = None if resume else warm_start_params(run_cfg, env, sac)
  if not resume:
    if run_cfg["preset"] == "auto":  # the run folder records what it resolved to
      run_cfg = {**run_cfg, "preset": sac_config.auto_preset()}
    run_cfg = {
      **run_cfg,
      "env_overrides": with_recorded_defaults(run_cfg["env_overrides"], env.config),
      "sac": dataclasses.asdict(sac),
      "device": str(jax.devices()[0]),
    }
    checkpoint.write_config(out, run_cfg)
  # Eval cadence: --eval-every (epochs) wins; None lets `train` take the config's
  # `eval_every_env_steps` (the preset's, or --eval-every-steps).
  eval_every = run_cfg.get("eval_every")
  eval_fn = _curve_eval_fn(env, sac, run_cfg, stop_at_success, stop_confirm_evals)

  total = run_cfg["env_steps"]
  hooks = _RunHooks(out, total, progress, startup, keep_params_every_steps)
  try:
    _, params, metrics = sac_train.train(
      env,
      sac,
      num_envs=run_cfg["num_envs"],
      seed=run_cfg["seed"],
      num_env_steps=total,
      progress_fn=hooks.progress_fn,
      eval_fn=eval_fn,
      eval_every=eval_every,
      checkpoint_fn=hooks.params_fn,
      checkpoint_every=eval_every,
      restore_params=init_params,
      state_checkpoint_fn=hooks.state_fn,
      restore_state_fn=hooks.restore_fn if resume else None,
      time_limit_s=time_limit_s,
      status_fn=hooks.status_fn,
      profile_dir=profile_dir,
      profile_trace_epochs=profile_trace_epochs,
      stop_fn=success_stop(stop_at_success, stop_patience),
    )
  except (
    checkpoint.CheckpointReadError,
    OSError,
    sac_train.NonFiniteLossError,
    KeyboardInterrupt,
  ) as e:
    return hooks.stopped(e)
  hooks.close()
  if profile_dir is not None:
    from impjax.agents import profile as profile_lib

    print(profile_lib.format_breakdown(profile_lib.read_profile(profile_dir)))
    trace = f", trace in {profile_dir}/trace" if profile_trace_epochs > 0 else ""
    print(f"profile: {profile_dir}/profile.json{trace}")
  return _report_done(metrics, total, out, hooks.t_start, stop_at_success, time_limit_s)


class _RunHooks:
  """`train`'s callbacks for a run folder: the metrics log (with the wall-clock continued across
  resumes), the progress bar or log lines, start-up phases, params/best/state checkpoints and
  the restore that supersedes log records past the checkpoint."""

  def __init__(
    self,
    out: str,
    total: int,
    progress: bool,
    startup: Any,
    keep_params_every_steps: int | None = None,
  ):
    from tqdm import tqdm

    self.out, self.total, self.progress, self.startup = out, total, progress, startup
    self.keep_params_every_steps = keep_params_every_steps
    # Wall-clock across resumes: `training/walltime` restarts with each process, so the log
    # also gets `training/walltime_total`, continued from the checkpointed epoch's record (set
    # when the checkpoint is restored: a damaged latest one falls back to the one before).
    self.walltime_offset = 0.0
    self.logger = LazyRunLogger(out)
    self.bar = tqdm(
      total=total, unit="step", disable=not progress, dynamic_ncols=True, smoothing=0.1
    )
    self.last: dict[str, Any] = {"steps": 0}
    self.t_start = time.time()
    self.best = BestEval()

  def status_fn(self, phase: str) -> None:
    from tqdm import tqdm

    startup, bar, progress, t_start, out = (
      self.startup, self.bar, self.progress, self.t_start, self.out
    )  # fmt: skip
    if not startup.enter(phase):
      return
    if phase != "training":
      bar.set_description(startup.label(phase))
      if not progress:
        print(f"[{time.time() - t_start:7.1f}s] {startup.label(phase)}", flush=True)
      return
    bar.set_description("training")
    info = startup.breakdown()
    with open(os.path.join(out, "startup.json"), "w") as f:
      json.dump(info, f, indent=1)
    tqdm.write(startup.describe(), file=sys.stdout)

  def progress_fn(self, env_steps: int, metrics: dict) -> None:
    from tqdm import tqdm

    if "eval/episode_success" in metrics:
      self.best.update(metrics["eval/episode_success"])
    metrics = {
      **metrics,
      "training/walltime_total": self.walltime_offset + metrics.get("training/walltime", 0.0),
    }
    self.logger.log(env_steps, metrics)
    self.bar.update(env_steps - self.last["steps"])
    self.last["steps"] = env_steps
    post = {
      "sps": f"{metrics.get('training/sps', float('nan')):.0f}",
      "reward": f"{metrics.get('training/primitive_reward', float('nan')):.2f}",
    }
    if "eval/episode_success" in metrics:
      self.last["eval"] = metrics["eval/episode_success"]
    if "eval" in self.last:
      post["eval_success"] = f"{self.last['eval']:.2f}"
    self.bar.set_postfix(post)
    line = eval_line(env_steps, metrics)
    if line is not None:  # above the bar: what the eval reached, while success is still 0
      tqdm.write(f"[{time.time() - self.t_start:7.1f}s] {line}", file=sys.stdout)
    if not self.progress:
      print(
        f"[{time.time() - self.t_start:7.1f}s] steps {env_steps}/{self.total} "
        + " ".join(f"{k}={v}" for k, v in post.items()),
        flush=True,
      )

  def params_fn(self, epoch: int, env_steps: int, params) -> None:
    from impjax import checkpoint

    checkpoint.save_tree(self.out, "params", epoch, params)
    if self.best.take_improvement():
      checkpoint.save_tree(self.out, "best", epoch, params, keep=1)
    if self.keep_params_every_steps is not None:
      checkpoint.save_snapshot(self.out, epoch, env_steps, params, self.keep_params_every_steps)

  def state_fn(self, epoch: int, env_steps: int, state) -> None:
    from impjax import checkpoint

    checkpoint.save_tree(self.out, "checkpoints", epoch, {"state": state, "env_steps": env_steps})

  def restore_fn(self, like):
    from impjax import checkpoint

    epoch, tree = checkpoint.restore_latest(
      self.out, "checkpoints", {"state": like, "env_steps": 0}, on_skip=checkpoint.warn_skipped
    )
    logged = supersede_rows(self.out, epoch)
    self.walltime_offset = walltime_at(logged, epoch)
    self.best.best = best_success(logged)
    return tree["state"], int(tree["env_steps"])

  def close(self) -> None:
    self.bar.close()
    self.logger.close()

  def stopped(self, e: BaseException) -> int:
    """Closes the bar and log after `train` raised ``e``; says why and how to go on."""
    from impjax import checkpoint
    from impjax.agents import train as sac_train

    out, bar, logger = self.out, self.bar, self.logger
    if isinstance(e, checkpoint.CheckpointReadError):
      bar.close()
      logger.close()
      return _error(f"cannot resume: {e}")
    if isinstance(e, OSError):  # a full disk, while checkpointing or logging
      bar.close()
      with contextlib.suppress(OSError):
        logger.close()
      kept = checkpoint.latest_step(out)
      print(
        f"impjax train: stopped: {e}. "
        + (
          f"The checkpoints up to epoch {kept} are intact: free some space, then continue with "
          f"impjax train --out {out} --resume"
          if kept is not None
          else "No checkpoint was written yet."
        ),
        file=sys.stderr,
      )
      return 1
    if isinstance(e, sac_train.NonFiniteLossError):
      bar.close()
      with contextlib.suppress(OSError):
        checkpoint.save_tree(out, "params", e.epoch, e.params)
      logger.close()
      print(
        f"impjax train: stopped: {e}. Saved the last good parameters to {out}/params/{e.epoch}. "
        "Lower the learning rates (--sac policy_learning_rate=...) or the reward scale.",
        file=sys.stderr,
      )
      return 1
    if isinstance(e, KeyboardInterrupt):
      bar.close()
      logger.close()
      print(f"\ninterrupted; continue with: impjax train --out {out} --resume", file=sys.stderr)
      return 130
    raise e


def eval_line(env_steps: int, metrics: dict) -> str | None:
  """One line for a curve eval: its success, the confirming evals' and the fraction of episodes
  that reached each task stage (Wipe half wiped, Cleanup can grasped, ...), which move long
  before success does; None for an epoch without an eval."""
  from impjax.metrics import CONFIRM_KEY, most_reached_first

  if "eval/episode_success" not in metrics:
    return None
  line = f"eval at {env_steps} env steps: success {metrics['eval/episode_success']:.2f}"
  if CONFIRM_KEY in metrics:
    line += f" ({metrics['eval/confirm_rounds']:.0f} fresh evals: {metrics[CONFIRM_KEY]:.2f})"
  stages = {k.removeprefix("eval/stage/"): v for k, v in metrics.items() if "eval/stage/" in k}
  if stages:
    line += "; stages " + ", ".join(
      f"{k} {100 * stages[k]:.0f} %" for k in most_reached_first(stages)
    )
  return line


def _report_done(
  metrics: dict,
  total: int,
  out: str,
  t_start: float,
  stop_at_success: float | None,
  time_limit_s: float | None,
) -> int:
  """The run's last lines: why it stopped early (if it did), steps, time, final success."""
  from impjax.metrics import CONFIRM_KEY, reaches_target

  success = metrics.get("eval/episode_success", math.nan)
  if metrics.get("training/stopped_early"):
    why = (
      f"eval success reached {stop_at_success}"
      if stop_at_success is not None and reaches_target(success, stop_at_success)
      else f"time limit {time_limit_s} s"
    )
    print(f"stopped early: {why}")
  final = f"final eval success {success:.2f}"
  if CONFIRM_KEY in metrics:  # fresh episodes, not selected for reaching the target
    rounds = metrics["eval/confirm_rounds"]
    final += f" ({rounds:.0f} fresh evals of the same params: {metrics[CONFIRM_KEY]:.2f})"
  print(
    f"done: {metrics.get('training/env_steps', total)} env steps in "
    f"{time.time() - t_start:.0f} s; {final}; run folder {out}"
  )
  return 0

"""``impjax bench``: physics / control / primitive throughput of the MJX envs vs MuJoCo C.

Per task and batch size, on the current JAX device:
- ``mjx``: control steps/s (jitted, vmapped ``env.control_step`` in a ``lax.scan``, random
  uniform actions), physics steps/s (``n_substeps`` x control steps/s, the impedance controller
  on fresh kinematics every substep) and primitive calls/s (jitted, vmapped ``env.step``);
- ``mjx-raw``: plain ``mjx.step`` in a ``lax.scan``, no controller (the controller's overhead);
- ``mujoco-c`` (one env, one thread, an ``mj_step`` loop) and ``mujoco-c-rollout``
  (``mujoco.rollout`` over the batch, ``nthread = os.cpu_count()``): raw physics on the same
  ``env.mj_model``, the CPU baseline;
- ``mjx-controlled`` and ``c`` (``--backend c``): the impedance-controlled physics alone (no
  primitive logic), in MJX and in MuJoCo C through jitted host callbacks
  (:mod:`envs_mjx.backend_c`), same controller function: does the C backend pay?
- ``c-env`` (``--backend c``): the whole env's control steps/s with ``backend='c'`` (physics in
  MuJoCo C, primitive logic, reward and observation as ``mjx``), same actions as ``mjx``.
Raw physics runs from the envs' reset states under a constant gravity-compensation torque, so
the arm hovers as under the controller and MuJoCo C sees the contacts it would see in the task.
MJX cost does not depend on the state (every branch is computed), so batches are tiled from 8
distinct resets to save a compile. Compile time is measured ahead of time
(``jit(...).lower().compile()``) and reported separately; a warm-up run is excluded; figures are
the median of the timed repeats.

Also reported: the "emitter guard", jitted kinematics of an 8-deep hinge chain: ~1 ms with the
XLA:CPU flag of :mod:`impjax._xla_flags` in effect, ~1 s without (see docs/benchmarks.md).

``impjax bench --task lift --num-envs 1,64,1024 [--json out.json] [--steps N] [--all]``

``impjax bench --learner``: the SGD step over batch sizes and widths, and end-to-end training
over ``--num-envs`` (:mod:`impjax.bench_learner`).
"""

from __future__ import annotations

import argparse
import contextlib
import functools
import json
import os
import pathlib
import platform
import statistics
import sys
import time
import warnings
from collections.abc import Callable, Sequence
from typing import Any

from impjax import (
  _xla_flags,  # noqa: F401  (before JAX starts)
  validation,
)

ALL_BATCH_SIZES = (1, 4, 16, 64, 256, 1024, 4096, 16384)
CPU_MAX_ENVS = 1024  # --all on CPU: larger batches only get slower per env and take minutes
GUARD_SLOW_MS = 20.0  # the chain takes ~1 ms when the flag works, ~1 s when it does not
NUM_DISTINCT_RESETS = 8


def add_arguments(parser: argparse.ArgumentParser) -> None:
  parser.add_argument("--task", default="lift", help="registered task (envs_mjx.names())")
  parser.add_argument(
    "--num-envs",
    default=None,
    help="comma-separated batch sizes (default 1,64,1024; with --all: 1..16384, or these)",
  )
  parser.add_argument(
    "--steps", type=int, default=5, help="control steps per timed scan (default 5)"
  )
  parser.add_argument("--repeats", type=int, default=3, help="timed repeats, median reported")
  parser.add_argument(
    "--budget-s",
    type=float,
    default=60.0,
    help="per figure: fewer repeats (at least 1) when one run takes longer than this / repeats",
  )
  parser.add_argument("--json", type=pathlib.Path, default=None, help="write results here")
  parser.add_argument(
    "--all",
    action="store_true",
    help=f"every task over batch sizes {ALL_BATCH_SIZES[0]}..{ALL_BATCH_SIZES[-1]} as memory "
    f"allows (CPU: up to {CPU_MAX_ENVS}, see --max-envs)",
  )
  parser.add_argument("--max-envs", type=int, default=None, help="cap the batch sizes of --all")
  parser.add_argument(
    "--backend",
    choices=("mjx", "c"),
    default="mjx",
    help="'mjx': time the env (default); 'c': also time the impedance-controlled physics "
    "alone, in MJX (row 'mjx-controlled') and in MuJoCo C through jitted host callbacks "
    "(envs_mjx.backend_c, row 'c'), and the env's control_step with backend='c' (row 'c-env'), "
    "to see whether the C backend pays",
  )
  parser.add_argument("--no-primitive", action="store_true", help="skip primitive calls/s")
  parser.add_argument("--no-c", action="store_true", help="skip the MuJoCo C baselines")
  parser.add_argument(
    "--train-envs",
    default=None,
    help="comma-separated batch sizes at which to time SAC updates/s and end-to-end training "
    "env steps/s (the fast preset; one training compile each). Default: none, or with --all "
    "the smallest and largest batch size",
  )
  parser.add_argument("--sgd-steps", type=int, default=50, help="SGD steps per timed scan")
  parser.add_argument(
    "--plot", type=pathlib.Path, default=None, help="throughput-vs-batch-size figure (PNG)"
  )
  parser.add_argument(
    "--env",
    action="append",
    default=[],
    metavar="KEY=VALUE",
    help="env config override (repeatable), as impjax train's, e.g. --env inverse=lapack",
  )
  parser.add_argument("--seed", type=int, default=0)
  parser.add_argument(
    "--overhead-envs",
    default=None,
    help="comma-separated batch sizes for the mjx-raw and mjx-replay rows (default: every "
    "batch size; 'none' for none). Each costs two more compiles per batch size",
  )
  parser.add_argument(
    "--jobs",
    type=int,
    default=1,
    help="worker processes (GPU: compile in parallel, time one at a time; see "
    "impjax.bench_jobs). Default 1: everything in this process",
  )
  parser.add_argument(
    "--no-pause",
    action="store_true",
    help="with --jobs: let the other workers run while one times (faster; timings then "
    "compete with their compiles)",
  )
  # Set by the --jobs parent for its workers.
  parser.add_argument("--timing-lock", default=None, help=argparse.SUPPRESS)
  parser.add_argument("--save-reset", type=pathlib.Path, default=None, help=argparse.SUPPRESS)
  parser.add_argument("--no-sac", action="store_true", help=argparse.SUPPRESS)


# ---- device and timing helpers --------------------------------------------------------------
def cpu_model() -> str:
  try:
    with open("/proc/cpuinfo") as f:
      for line in f:
        if line.startswith("model name"):
          return line.split(":", 1)[1].strip()
  except OSError:
    pass
  return platform.processor() or platform.machine()


def device_description() -> str:
  """E.g. ``cpu (cpu): Intel(R) Xeon(R) Processor, 2 cores`` or ``gpu (NVIDIA H100 ...)``."""
  import jax

  dev = jax.devices()[0]
  count = f"{jax.device_count()}x " if jax.device_count() > 1 else ""
  host = f"{cpu_model()}, {os.cpu_count()} cores"
  return f"{dev.platform} ({count}{dev.device_kind}); host CPU: {host}"


def _block(x: Any) -> Any:
  import jax

  return jax.block_until_ready(x)


# With ``--jobs``, worker processes share one device: they compile in parallel but take this
# file lock (``--timing-lock``) for every timed section, so no two time at once.
TIMING_LOCK: str | None = None


def peer_pids(lock: str) -> list[int]:
  """The other workers' pids, from ``LOCK.pids`` (written by the ``--jobs`` parent)."""
  try:
    text = pathlib.Path(lock + ".pids").read_text()
  except OSError:
    return []
  return [int(x) for x in text.split() if x.strip().isdigit() and int(x) != os.getpid()]


def signal_pids(pids: Sequence[int], sig: int) -> None:
  for pid in pids:
    try:
      os.kill(pid, sig)
    except ProcessLookupError:  # exited meanwhile
      pass


@contextlib.contextmanager
def file_lock(path: str) -> Any:
  """Holds an exclusive ``flock`` on ``path`` (blocking until it is free)."""
  import fcntl

  with open(path, "a") as f:
    fcntl.flock(f, fcntl.LOCK_EX)
    try:
      yield
    finally:
      fcntl.flock(f, fcntl.LOCK_UN)


@contextlib.contextmanager
def timing_lock() -> Any:
  """Holds the ``TIMING_LOCK`` file lock (no-op without one) for the enclosed timing.

  The other workers listed in ``TIMING_LOCK.pids`` are stopped (SIGSTOP) meanwhile: a
  compiling neighbour would take host cores from the timed process and put untimed work on
  the device, which halved some figures of the first ``--jobs`` run.
  """
  if TIMING_LOCK is None:
    yield
    return
  import signal

  with file_lock(TIMING_LOCK):
    peers = peer_pids(TIMING_LOCK)
    signal_pids(peers, signal.SIGSTOP)
    try:
      yield
    finally:
      signal_pids(peers, signal.SIGCONT)


def time_call(
  fn: Callable[[], Any], repeats: int, budget_s: float, min_sample_s: float = 0.2
) -> tuple[float, int]:
  """Median wall time of one ``fn()`` over timed samples, after one untimed warm-up call.

  A sample loops ``fn`` enough times to last ``min_sample_s`` (timer and dispatch noise);
  fewer samples (at least one) when ``repeats`` of them would exceed ``budget_s``.
  Returns (seconds per call, number of samples). Holds `timing_lock` throughout.
  """
  with timing_lock():
    return _time_call(fn, repeats, budget_s, min_sample_s)


def _time_call(
  fn: Callable[[], Any], repeats: int, budget_s: float, min_sample_s: float
) -> tuple[float, int]:
  t = time.perf_counter()
  _block(fn())
  warm = max(time.perf_counter() - t, 1e-9)
  inner = max(1, int(min_sample_s // warm))
  n = max(1, min(repeats, int(budget_s // (warm * inner))))
  times = []
  for _ in range(n):
    t = time.perf_counter()
    for _ in range(inner):
      out = fn()
    _block(out)
    times.append((time.perf_counter() - t) / inner)
  return statistics.median(times), n


def compile_timed(fn: Callable, *args: Any) -> tuple[Any, float]:
  """Ahead-of-time compile (so compile time is measured alone); returns (executable, seconds)."""
  import jax

  t = time.perf_counter()
  exe = jax.jit(fn).lower(*args).compile()
  return exe, time.perf_counter() - t


def _memory_fits(exe: Any) -> bool:
  """False when the executable's own estimate exceeds the device's (or host's) free memory."""
  import jax

  try:
    mem = exe.memory_analysis()
    need = mem.temp_size_in_bytes + mem.argument_size_in_bytes + mem.output_size_in_bytes
  except Exception:  # not every backend reports it
    return True
  dev = jax.devices()[0]
  if dev.platform == "cpu":
    try:
      with open("/proc/meminfo") as f:
        info = {ln.split(":")[0]: int(ln.split()[1]) * 1024 for ln in f}
      return need < 0.8 * info["MemAvailable"]
    except (OSError, KeyError, ValueError):
      return True
  stats = dev.memory_stats() or {}
  limit = stats.get("bytes_limit")
  return limit is None or need < 0.9 * (limit - stats.get("bytes_in_use", 0))


class OutOfMemory(RuntimeError):
  pass


def _is_oom(e: BaseException) -> bool:
  return isinstance(e, MemoryError | OutOfMemory) or "RESOURCE_EXHAUSTED" in str(e)


# ---- emitter guard --------------------------------------------------------------------------
def hinge_chain_xml(depth: int = 8) -> str:
  body = ""
  for i in reversed(range(depth)):
    body = (
      f'<body name="b{i}" pos="0 0 0.1"><joint name="j{i}" type="hinge" axis="{i % 2} 1 0"/>'
      f'<geom type="capsule" size="0.02" fromto="0 0 0 0 0 0.1" mass="0.1"/>{body}</body>'
    )
  return f"<mujoco><worldbody>{body}</worldbody></mujoco>"


def emitter_guard(depth: int = 8, calls: int = 20) -> dict[str, float]:
  """ms per call of jitted ``mjx.kinematics`` on a ``depth``-deep hinge chain, and compile s."""
  import jax
  import mujoco
  import numpy as np
  from mujoco import mjx

  m = mujoco.MjModel.from_xml_string(hinge_chain_xml(depth))
  mx = mjx.put_model(m)
  d = mjx.make_data(mx).replace(qpos=jax.numpy.asarray(np.linspace(0.1, 0.8, m.nq), "float32"))
  exe, compile_s = compile_timed(lambda d: mjx.kinematics(mx, d), d)
  _block(exe(d))
  times = []
  for _ in range(calls):
    t = time.perf_counter()
    _block(exe(d))
    times.append(time.perf_counter() - t)
    if times[-1] > 2.0:  # broken: ~1 s a call (depth 8); no need to sit through all of them
      break
  return {"kinematics_ms": 1e3 * statistics.median(times), "compile_s": compile_s}


# ---- MJX measurements -----------------------------------------------------------------------
def _tile(tree: Any, n: int) -> Any:
  import jax
  import jax.numpy as jnp

  def f(x):
    idx = jnp.arange(n) % x.shape[0]
    return x[idx]

  return jax.tree.map(f, tree)


def _gravity_comp_ctrl(env, qpos) -> Any:
  """Constant arm torques that hold the reset pose (qfrc_bias at rest), fingers open."""
  import mujoco
  import numpy as np

  m = env.mj_model
  d = mujoco.MjData(m)
  d.qpos[:] = np.asarray(qpos, np.float64)
  mujoco.mj_forward(m, d)
  ctrl = np.zeros(m.nu)
  ctrl[env._arm_act] = d.qfrc_bias[env._arm_dof]
  if env._finger_act.size:
    ctrl[env._finger_act] = m.actuator_ctrlrange[env._finger_act, 1]
  return ctrl


def _random_action_scan(step, n: int, a_dim: int, steps: int):
  """``(states, key) -> lax.scan`` of ``steps`` vmapped ``step(s, a)`` calls on uniform random
  actions; ``step`` returns the next states or ``(states, per-step output)``."""
  import jax

  def scan(s, k):
    def body(s, k):
      a = jax.random.uniform(k, (n, a_dim), minval=-1.0, maxval=1.0)
      out = jax.vmap(step)(s, a)
      return out if isinstance(out, tuple) else (out, None)

    return jax.lax.scan(body, s, jax.random.split(k, steps))

  return scan


def bench_mjx(env, states, n: int, args) -> dict[str, Any]:
  """Control steps/s and primitive calls/s of (a batch of ``n``) ``env``."""
  import jax

  e = env
  key = jax.random.PRNGKey(args.seed + 1)
  a_dim = env.action_size

  def control_scan(s, k):
    return _random_action_scan(e.control_step, n, a_dim, args.steps)(s, k)[0]

  row: dict[str, Any] = {"compile_detail_s": {}}
  exe, row["compile_detail_s"]["control_scan"] = compile_timed(control_scan, states, key)
  if not _memory_fits(exe):
    raise OutOfMemory(f"control scan with {n} envs does not fit in memory")
  sec, reps = time_call(lambda: exe(states, key), args.repeats, args.budget_s)
  row["control_steps_per_s"] = n * args.steps / sec
  row["physics_steps_per_s"] = row["control_steps_per_s"] * env.n_substeps
  row["control_repeats"] = reps

  row["primitive_calls_per_s"] = None
  if not args.no_primitive:

    def primitive(s, k):
      a = jax.random.uniform(k, (n, a_dim), minval=-1.0, maxval=1.0)
      return jax.vmap(e.step)(s, a)

    exe, row["compile_detail_s"]["primitive"] = compile_timed(primitive, states, key)
    sec, reps = time_call(lambda: exe(states, key), args.repeats, args.budget_s)
    row["primitive_calls_per_s"] = n / sec
    row["primitive_repeats"] = reps
    row["control_steps_per_primitive_call"] = env._max_calls  # lock-step masked scan
  row["compile_s"] = sum(row["compile_detail_s"].values())
  return row


def bench_mjx_replay(env, states, n: int, args) -> dict[str, Any]:
  """Plain ``mjx.step`` replaying the controls the env's control steps produced.

  The same random actions as `bench_mjx` (same key), recorded per substep, then played back
  open loop from the same states through ``mjx.step`` with each env's randomised model: the
  same trajectory, contacts and solver iterations as the env row, without the controller,
  primitive logic, affordances and reward. ``mjx-raw`` instead holds the arm still at its reset
  pose, where MJX's solver (a ``while_loop`` that stops at its tolerance) may need fewer
  iterations than under a moving, contacting arm.
  """
  import functools

  import jax
  from mujoco import mjx

  key = jax.random.PRNGKey(args.seed + 1)
  a_dim = env.action_size
  record_step = functools.partial(env.control_step, record_ctrl=True)

  def record(s, k):
    _, ctrls = _random_action_scan(record_step, n, a_dim, args.steps)(s, k)  # [T, n, sub, nu]
    return ctrls.swapaxes(1, 2).reshape((-1, n, ctrls.shape[-1]))

  ctrls = _block(jax.jit(record)(states, key))
  # Each env's randomised model fields, batched as inside the env's vmapped control step; the
  # rest of the model is shared (in_axes None), so the replay reads the same memory.
  fields = tuple(env.randomized_model_fields)
  per_env = jax.jit(
    jax.vmap(lambda info: {f: getattr(env.randomized_model(info), f) for f in fields})
  )(states.info)
  m = env.mjx_model
  models = m.replace(**per_env)
  axes = jax.tree.map(lambda _: None, m).replace(**dict.fromkeys(fields, 0))
  step = jax.vmap(lambda mm, d, c: mjx.step(mm, d.replace(ctrl=c)), in_axes=(axes, 0, 0))

  def replay(models, d, ctrls):
    return jax.lax.scan(lambda d, c: (step(models, d, c), None), d, ctrls)[0]

  exe, compile_s = compile_timed(replay, models, states.data, ctrls)
  sec, reps = time_call(lambda: exe(models, states.data, ctrls), args.repeats, args.budget_s)
  return {
    "physics_steps_per_s": n * ctrls.shape[0] / sec,
    "compile_s": compile_s,
    "repeats": reps,
    "scope": "mjx.step replaying the env's recorded controls (same trajectory)",
  }


def bench_mjx_raw(env, states, n: int, args) -> dict[str, Any]:
  """Plain ``mjx.step`` (no controller), same model, states and physics step count."""
  import jax
  import jax.numpy as jnp
  from mujoco import mjx

  m = env.mjx_model
  nstep = args.steps * env.n_substeps
  ctrl = jnp.asarray(_gravity_comp_ctrl(env, states.data.qpos[0]), jnp.float32)
  data = states.data.replace(ctrl=jnp.broadcast_to(ctrl, states.data.ctrl.shape))

  def raw(d):
    def body(d, _):
      return jax.vmap(mjx.step, in_axes=(None, 0))(m, d), None

    d, _ = jax.lax.scan(body, d, None, length=nstep)
    return d

  exe, compile_s = compile_timed(raw, data)
  sec, reps = time_call(lambda: exe(data), args.repeats, args.budget_s)
  return {"physics_steps_per_s": n * nstep / sec, "compile_s": compile_s, "repeats": reps}


def _controlled_targets(env, states, n: int, seed: int) -> tuple[Any, Any, Any, Any]:
  """Per-env setpoints 0-5 cm from the reset EE pose, its yaw, random K, open gripper."""
  import jax
  import jax.numpy as jnp

  from envs_mjx.base import FINGER_OPEN
  from impjax.control import yaw_of

  ctrl = env.config.controller
  k1, k2 = jax.random.split(jax.random.PRNGKey(seed + 2))
  pos = states.data.site_xpos[:, env._site]
  rot = states.data.site_xmat[:, env._site].reshape(n, 3, 3)
  setpoint = pos + jax.random.uniform(k1, (n, 3), minval=-0.05, maxval=0.05)
  k = jax.random.uniform(k2, (n, 4), minval=ctrl.k_min, maxval=ctrl.k_max)
  return setpoint, jax.vmap(yaw_of)(rot), k, jnp.full((n,), FINGER_OPEN)


def bench_controlled(env, states, n: int, args, backend: str) -> dict[str, Any]:
  """Physics under the impedance controller only (no primitive logic, reward, observation).

  ``backend='mjx'``: ``step_with_controller`` with ``env.arm_torque``; ``'c'``: MuJoCo C via
  :class:`envs_mjx.backend_c.CPhysics`, the same torque function on C readouts.
  """
  import jax
  import jax.numpy as jnp
  import numpy as np

  from envs_mjx import physics

  setpoint, yaw, k, grip = _controlled_targets(env, states, n, args.seed)
  nstep = args.steps * env.n_substeps
  if backend == "mjx":
    m = env.mjx_model

    def one(d, sp, y, kk, g):
      info = {"setpoint": sp, "setpoint_yaw": y, "stiffness": kk}

      def controller(dd):
        tau = env.arm_torque(m, dd, info)
        return jnp.zeros(env.mj_model.nu).at[env._arm_act].set(tau).at[env._finger_act].set(g)

      return physics.step_with_controller(m, d, controller)[0]

    def fn(d):
      body = lambda d, _: (jax.vmap(one)(d, setpoint, yaw, k, grip), None)
      return jax.lax.scan(body, d, None, length=nstep)[0]

    x0 = states.data
  else:
    from envs_mjx import backend_c

    cp = backend_c.CPhysics(env)
    x0 = jnp.asarray(
      cp.state_from_qpos_qvel(
        np.asarray(states.data.qpos), np.asarray(states.data.qvel), np.asarray(states.data.ctrl)
      )
    )

    def fn(s):
      def body(s, _):
        return jax.vmap(cp.control_substeps)(s, setpoint, yaw, k, grip)[0], None

      return jax.lax.scan(body, s, None, length=args.steps)[0]

  exe, compile_s = compile_timed(fn, x0)
  sec, reps = time_call(lambda: exe(x0), args.repeats, args.budget_s)
  phys = n * nstep / sec
  return {
    "physics_steps_per_s": phys,
    "control_steps_per_s": phys / env.n_substeps,
    "compile_s": compile_s,
    "repeats": reps,
    "scope": "controlled physics only (no primitive logic, reward or observation)",
    **({"nthread": cp.nthread} if backend == "c" else {}),
  }


# ---- MuJoCo C baselines ---------------------------------------------------------------------
def _c_initial_states(env, states, n: int) -> Any:
  import mujoco
  import numpy as np

  m = env.mj_model
  d = mujoco.MjData(m)
  spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
  qpos, qvel = np.asarray(states.data.qpos, np.float64), np.asarray(states.data.qvel, np.float64)
  out = np.zeros((n, mujoco.mj_stateSize(m, spec)))
  for i in range(n):
    d.qpos[:], d.qvel[:] = qpos[i], qvel[i]
    mujoco.mj_forward(m, d)
    mujoco.mj_getState(m, d, out[i], spec)
  return out


def bench_c_step(env, states, args) -> dict[str, Any]:
  """One env, one thread: ``mj_step`` loop of ``steps x n_substeps`` steps from a reset state."""
  import mujoco
  import numpy as np

  m = env.mj_model
  d = mujoco.MjData(m)
  spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
  init = _c_initial_states(env, states, 1)[0]
  ctrl = _gravity_comp_ctrl(env, np.asarray(states.data.qpos[0]))
  nstep = args.steps * env.n_substeps

  def run():
    mujoco.mj_setState(m, d, init, spec)
    d.ctrl[:] = ctrl
    for _ in range(nstep):
      mujoco.mj_step(m, d)

  sec, reps = time_call(run, args.repeats, args.budget_s)
  return {"physics_steps_per_s": nstep / sec, "repeats": reps, "nthread": 1}


def bench_c_rollout(env, states, n: int, args) -> dict[str, Any]:
  """``mujoco.rollout`` of the batch with every CPU thread, open loop (gravity compensation)."""
  import mujoco
  import numpy as np
  from mujoco import rollout

  m = env.mj_model
  nthread = os.cpu_count() or 1
  nstep = args.steps * env.n_substeps
  init = _c_initial_states(env, states, n)
  control = np.broadcast_to(
    _gravity_comp_ctrl(env, np.asarray(states.data.qpos[0])), (n, nstep, m.nu)
  )
  control = np.ascontiguousarray(control)
  datas = [mujoco.MjData(m) for _ in range(nthread)]
  state_out = np.zeros((n, nstep, init.shape[1]))
  with rollout.Rollout(nthread=nthread) as r:

    def run():
      r.rollout(m, datas, init, control, nstep=nstep, state=state_out)

    sec, reps = time_call(run, args.repeats, args.budget_s)
  return {
    "physics_steps_per_s": n * nstep / sec,
    "repeats": reps,
    "nthread": nthread,
  }


# ---- learner and end-to-end training ----------------------------------------------------------
def bench_sac_updates(env, args) -> dict[str, Any]:
  """SGD steps/s of the hybrid SAC learner (fast preset) on random transitions of this env."""
  import jax
  import jax.numpy as jnp

  from impjax.agents import config as sac_config
  from impjax.agents import train as sac_train
  from impjax.agents.types import Transition

  cfg = sac_config.get_config("fast")
  networks = sac_train.make_networks(env, cfg)
  sgd = sac_train.make_sgd_step(networks, cfg, axis_name=None)
  k_l, k_o, k_a, k_r, k_n = jax.random.split(jax.random.PRNGKey(args.seed + 3), 5)
  learner = sac_train.init_learner(networks, cfg, k_l)
  b = cfg.batch_size
  obs_size = env.observation_size
  transitions = Transition(
    obs=jax.random.normal(k_o, (b, obs_size)),
    action=jax.random.uniform(k_a, (b, env.action_size), minval=-1.0, maxval=1.0),
    reward=jax.random.normal(k_r, (b,)),
    next_obs=jax.random.normal(k_n, (b, obs_size)),
    discount=jnp.ones((b,)),
  )

  def updates(learner, key):
    def body(learner, k):
      learner, _ = sgd(learner, transitions, k, jnp.int32(100))
      return learner, None

    learner, _ = jax.lax.scan(body, learner, jax.random.split(key, args.sgd_steps))
    return learner

  key = jax.random.PRNGKey(args.seed + 4)
  exe, compile_s = compile_timed(updates, learner, key)
  sec, reps = time_call(lambda: exe(learner, key), args.repeats, args.budget_s)
  return {
    "sgd_steps_per_s": args.sgd_steps / sec,
    "batch_size": b,
    "compile_s": compile_s,
    "repeats": reps,
  }


def bench_training(env, n: int, args, epochs: int = 4) -> dict[str, Any]:
  """End-to-end `impjax.agents.train` env steps/s (fast preset, rollout + SGD in one call).

  Runs ``epochs`` epochs after a short prefill; the first epoch (compilation) is excluded and
  the median of the others is reported.
  """
  from impjax.agents import config as sac_config
  from impjax.agents import train as sac_train

  cfg = sac_config.get_config("fast")
  cfg = cfg.replace(prefill_env_steps=n * 2, replay_capacity=max(cfg.replay_capacity, 4 * n))
  times: list[float] = []
  # Compilation happens inside train's first epoch, so the lock covers all of it.
  with timing_lock():
    t = time.perf_counter()
    sac_train.train(
      env,
      cfg,
      num_envs=n,
      seed=args.seed,
      num_epochs=epochs,
      progress_fn=lambda steps, m: times.append(float(m["training/epoch_time"])),
    )
    total_s = time.perf_counter() - t
  steps = cfg.rollout_steps(n) * n
  epoch_s = statistics.median(times[1:])
  return {
    "training_env_steps_per_s": steps / epoch_s,
    "training_updates_per_s": cfg.updates_per_epoch / epoch_s,
    "env_steps_per_epoch": steps,
    "updates_per_epoch": cfg.updates_per_epoch,
    "first_epoch_s": times[0],
    "total_s": total_s,
  }


def print_learner_table(rows: Sequence[dict[str, Any]], file=sys.stdout) -> None:
  sac = [r for r in rows if r["backend"] == "sac"]
  train = [r for r in rows if r["backend"] == "train"]
  if not sac and not train:
    return
  print("\nlearner (fast preset):", file=file)
  for r in sac:
    print(
      f"  {r['task']}: SAC SGD steps/s {r['sgd_steps_per_s']:,.0f} (batch {r['batch_size']})",
      file=file,
    )
  for r in train:
    print(
      f"  {r['task']} x{r['num_envs']}: training env steps/s "
      f"{r['training_env_steps_per_s']:,.0f} ({r['env_steps_per_epoch']} env steps + "
      f"{r['updates_per_epoch']} SGD steps per epoch; first epoch {r['first_epoch_s']:.0f} s)",
      file=file,
    )


def plot_throughput(rows: Sequence[dict[str, Any]], path: pathlib.Path, device: str) -> None:
  """Physics steps/s against batch size per task: MJX (controller on), raw MJX, MuJoCo C."""
  import matplotlib

  matplotlib.use("Agg")
  import matplotlib.pyplot as plt

  tasks = sorted({r["task"] for r in rows if r["backend"] == "mjx" and r.get("num_envs")})
  fig, axes = plt.subplots(1, max(1, len(tasks)), figsize=(4 * max(1, len(tasks)), 3.4))
  axes = [axes] if len(tasks) <= 1 else list(axes)
  series = (
    ("mjx", "physics_steps_per_s", "MJX + controller"),
    ("mjx-raw", "physics_steps_per_s", "mjx.step"),
    ("mujoco-c-rollout", "physics_steps_per_s", "MuJoCo C rollout"),
    ("c", "physics_steps_per_s", "C backend + controller"),
    ("train", "training_env_steps_per_s", "training env steps/s"),
  )
  for ax, task in zip(axes, tasks, strict=False):
    for backend, key, label in series:
      pts = sorted(
        (r["num_envs"], r[key]) for r in rows if r["task"] == task and r["backend"] == backend
        and r.get(key)
      )  # fmt: skip
      if pts:
        ax.loglog(*zip(*pts, strict=True), "o-", label=label)
    c1 = [r for r in rows if r["task"] == task and r["backend"] == "mujoco-c"]
    if c1:
      ax.axhline(c1[0]["physics_steps_per_s"], ls=":", c="gray", label="MuJoCo C, 1 thread")
    ax.set_title(task)
    ax.set_xlabel("batch size (envs)")
    ax.grid(True, which="both", alpha=0.3)
  axes[0].set_ylabel("steps / s")
  axes[0].legend(fontsize=7)
  fig.suptitle(device, fontsize=8)
  fig.tight_layout()
  path.parent.mkdir(parents=True, exist_ok=True)
  fig.savefig(path, dpi=120)
  plt.close(fig)


# ---- driver ---------------------------------------------------------------------------------
def _row(task: str, backend: str, n: int, **figures: Any) -> dict[str, Any]:
  row = {
    "task": task,
    "backend": backend,
    "num_envs": n,
    "physics_steps_per_s": None,
    "control_steps_per_s": None,
    "primitive_calls_per_s": None,
  }
  row.update(figures)
  return row


def _fmt(x: float | None) -> str:
  if x is None:
    return "-"
  if x >= 100:
    return f"{x:,.0f}"
  return f"{x:.3g}"


def _ratio(a: float | None, b: float | None, digits: int = 3) -> str:
  return f"{a / b:.{digits}f}" if a and b else "-"


def print_table(rows: Sequence[dict[str, Any]], file=sys.stdout) -> None:
  """One line per (task, num_envs): MJX figures, raw MJX, MuJoCo C, and the ratios."""
  by_key: dict[tuple[str, int], dict[str, dict]] = {}
  c_step: dict[str, dict] = {}
  for r in rows:
    if r["backend"] == "mujoco-c":
      c_step[r["task"]] = r
    elif r["task"] != "hinge-chain-8" and r["backend"] not in ("sac", "train"):
      by_key.setdefault((r["task"], r["num_envs"]), {})[r["backend"]] = r
  controlled = any("c" in b for b in by_key.values())
  head = [
    "task", "envs", "MJX ctrl/s", "MJX phys/s", "prim/s", "raw mjx/s", "ctrl cost",
    "replay mjx/s", "cost same traj", "C mj_step/s", "C rollout/s", "MJX/mj_step",
    "MJX/rollout", "compile s",
  ]  # fmt: skip
  if controlled:
    head += ["MJX-ctl phys/s", "C-cb phys/s", "C-cb/MJX-ctl", "C-env ctrl/s", "C-env/MJX"]
  lines = [tuple(head)]
  for (task, n), b in sorted(by_key.items()):
    get = lambda backend, key="physics_steps_per_s", b=b: b.get(backend, {}).get(key)
    phys, raw_p, rop = get("mjx"), get("mjx-raw"), get("mujoco-c-rollout")
    rep = get("mjx-replay")
    cs = c_step.get(task, {}).get("physics_steps_per_s")
    comp = get("mjx", "compile_s")
    line = [
      task,
      str(n),
      _fmt(get("mjx", "control_steps_per_s")),
      _fmt(phys),
      _fmt(get("mjx", "primitive_calls_per_s")),
      _fmt(raw_p),
      _ratio(raw_p, phys, 2) + ("x" if raw_p and phys else ""),
      _fmt(rep),
      _ratio(rep, phys, 2) + ("x" if rep and phys else ""),
      _fmt(cs),
      _fmt(rop),
      _ratio(phys, cs),
      _ratio(phys, rop),
      f"{comp:.0f}" if comp else "-",
    ]
    if controlled:
      mc, cc = get("mjx-controlled"), get("c")
      ce, me = get("c-env", "control_steps_per_s"), get("mjx", "control_steps_per_s")
      line += [_fmt(mc), _fmt(cc), _ratio(cc, mc, 2), _fmt(ce), _ratio(ce, me, 2)]
    lines.append(tuple(line))
  widths = [max(len(line[i]) for line in lines) for i in range(len(head))]
  for i, line in enumerate(lines):
    print("  ".join(c.rjust(w) for c, w in zip(line, widths, strict=True)), file=file)
    if i == 0:
      print("  ".join("-" * w for w in widths), file=file)
  print(
    "ctrl cost = raw mjx.step steps/s (arm held still) / MJX physics steps/s under the "
    "controller; cost same traj = the same with mjx.step replaying the env's recorded controls "
    "(same trajectory, contacts and randomised models); "
    "MJX/mj_step, MJX/rollout = MJX physics steps/s (controller on) / MuJoCo C raw physics "
    "(one thread; all threads, same batch)",
    file=file,
  )
  if controlled:
    print(
      "MJX-ctl, C-cb: impedance-controlled physics only (no primitive logic), in MJX and in "
      "MuJoCo C through jitted host callbacks (envs_mjx.backend_c); C-env: the env's control_step "
      "with backend='c' (C-env/MJX: vs MJX ctrl/s)",
      file=file,
    )


def _batch_sizes(args) -> list[int]:
  import jax

  if not args.all or args.num_envs is not None:
    return _size_list(args.num_envs, [] if args.all else [1, 64, 1024], "--num-envs")
  cap = args.max_envs
  if cap is None:
    cap = CPU_MAX_ENVS if jax.devices()[0].platform == "cpu" else ALL_BATCH_SIZES[-1]
  return [n for n in ALL_BATCH_SIZES if n <= cap]


def annotate_ratios(rows: list[dict[str, Any]]) -> None:
  """Adds the cross-row ratios (vs MuJoCo C, vs raw and replayed ``mjx.step``) in place."""
  c_step = {r["task"]: r["physics_steps_per_s"] for r in rows if r["backend"] == "mujoco-c"}
  lookup = {(r["task"], r["backend"], r["num_envs"]): r for r in rows}
  for r in rows:
    if r["backend"] in ("mjx", "mjx-controlled", "c") and r.get("physics_steps_per_s"):
      ro = lookup.get((r["task"], "mujoco-c-rollout", r["num_envs"]))
      raw = lookup.get((r["task"], "mjx-raw", r["num_envs"]))
      if r["task"] in c_step:
        r["ratio_vs_c_mj_step"] = r["physics_steps_per_s"] / c_step[r["task"]]
      if ro:
        r["ratio_vs_c_rollout"] = r["physics_steps_per_s"] / ro["physics_steps_per_s"]
      if raw and r["backend"] != "c":  # MJX with vs without the controller
        r["controller_overhead"] = raw["physics_steps_per_s"] / r["physics_steps_per_s"]
      replay = lookup.get((r["task"], "mjx-replay", r["num_envs"]))
      if replay and r["backend"] == "mjx":  # the same trajectory with vs without
        r["overhead_same_trajectory"] = replay["physics_steps_per_s"] / r["physics_steps_per_s"]
  for r in rows:  # the env with backend='c' vs the same env in MJX
    mjx_row = lookup.get((r["task"], "mjx", r["num_envs"]))
    if r["backend"] == "c-env" and mjx_row and mjx_row.get("control_steps_per_s"):
      r["ratio_vs_mjx_env"] = r["control_steps_per_s"] / mjx_row["control_steps_per_s"]


@functools.cache  # save_json runs after every configuration; the versions do not change
def package_versions() -> dict[str, str | None]:
  from importlib import metadata

  out: dict[str, str | None] = {}
  for name in ("jax", "jaxlib", "mujoco", "mujoco-mjx", "brax"):
    try:
      out[name] = metadata.version(name)
    except metadata.PackageNotFoundError:
      out[name] = None
  return out


def save_json(path, device: str, overrides: dict, rows: list[dict[str, Any]], complete: bool):
  """Writes the rows so far: a bench cut off by a time limit keeps what it measured."""
  if path is None:
    return
  annotate_ratios(rows)
  path.parent.mkdir(parents=True, exist_ok=True)
  out = {
    "device": device,
    "versions": package_versions(),
    "env_overrides": overrides,
    "complete": complete,
    "rows": rows,
  }
  tmp = path.with_suffix(path.suffix + ".tmp")
  tmp.write_text(json.dumps(out, indent=2) + "\n")
  tmp.replace(path)


def guard_row() -> dict[str, Any]:
  """Runs the emitter guard, prints it (and a loud warning when MJX on CPU is slow); its row."""
  import jax

  guard = emitter_guard()
  slow = guard["kinematics_ms"] > GUARD_SLOW_MS
  print(
    f"emitter guard: jitted kinematics of an 8-deep hinge chain {guard['kinematics_ms']:.2f} ms "
    f"(expected ~1 ms on CPU; compile {guard['compile_s']:.1f} s)"
  )
  if slow and jax.devices()[0].platform == "cpu":
    msg = (
      "\n" + "!" * 96 + "\n"
      f"!!! XLA:CPU EMITTER GUARD FAILED: {guard['kinematics_ms']:.0f} ms for an 8-deep chain "
      f"(> {GUARD_SLOW_MS:.0f} ms).\n"
      "!!! MJX on CPU is ~100-1000x slower than it should be. The flag "
      f"{_xla_flags.CPU_FUSION_FLAG}\n"
      "!!! is missing (IMPJAX_KEEP_XLA_FLAGS=1? jax imported before impjax?) or no longer "
      "honoured by this jaxlib.\n!!! See /work/shared/reference/mjx_cpu.md and "
      "docs/benchmarks.md.\n" + "!" * 96
    )
    print(msg, file=sys.stderr)
    warnings.warn("XLA:CPU emitter guard failed: MJX on CPU is very slow", stacklevel=1)
  return _row("hinge-chain-8", "mjx-kinematics", 1, emitter_guard_ok=not slow, **guard)


def _size_list(text: str | None, default: list[int], flag: str) -> list[int]:
  """Comma-separated batch sizes (``none``: none; ``None``: the default)."""
  if text is None:
    return default
  if text.strip().lower() == "none":
    return []
  bad = SystemExit(
    f"impjax bench: error: {flag} wants positive batch sizes like 1,64,1024, got {text!r}"
  )
  try:
    sizes = [int(x) for x in text.split(",") if x.strip()]
  except ValueError:
    raise bad from None
  if any(n < 1 for n in sizes):
    raise bad
  return sizes


def train_batch_sizes(args: argparse.Namespace, sizes: list[int]) -> list[int]:
  """``--train-envs``, else with ``--all`` the smallest and largest batch size, else none."""
  default = sorted({sizes[0], sizes[-1]}) if args.all else []
  return _size_list(args.train_envs, default, "--train-envs")


def start(args: argparse.Namespace) -> tuple[dict, list[str], list[int], str]:
  """Checks the arguments and prints the header; (env overrides, tasks, batch sizes, device)."""
  import envs_mjx
  from impjax.cli_args import parse_overrides

  if not args.all and args.task not in envs_mjx.names():
    raise SystemExit(f"impjax bench: error: unknown task {args.task!r}; valid tasks: "
                     f"{', '.join(envs_mjx.names())}")  # fmt: skip
  tasks = envs_mjx.names() if args.all else [args.task]
  try:  # a bad --env would otherwise end in a traceback after the header, or in a worker
    overrides = parse_overrides(args.env, "env")
    for task in tasks:
      envs_mjx.default_config(task, **overrides)
  except (ValueError, TypeError) as e:
    raise SystemExit(f"impjax bench: error: --env: {e}") from None
  sizes = _batch_sizes(args)
  device = device_description()
  print(f"device: {device}")
  print(f"XLA_FLAGS={os.environ.get('XLA_FLAGS', '')!r}")
  if overrides:
    print(f"env overrides: {overrides}")
  return overrides, tasks, sizes, device


# What each flag allows; flags in UNSET are None when not given.
RUN_CHECKS: dict[str, validation.Kind] = {
  "steps": validation.POSITIVE_INT,
  "repeats": validation.POSITIVE_INT,
  "budget_s": validation.POSITIVE,
  "max_envs": validation.POSITIVE_INT,
  "sgd_steps": validation.POSITIVE_INT,
  "seed": validation.SEED,
  "jobs": validation.POSITIVE_INT,
}
UNSET = ("max_envs",)


def check_args(args: argparse.Namespace) -> None:
  """Every flag, before the workers or JAX start (raises SystemExit with one line)."""
  try:
    validation.check_args(args, RUN_CHECKS, skip_none=UNSET)
  except ValueError as e:
    raise SystemExit(f"impjax bench: error: {e}") from None
  for text, flag in (
    (args.num_envs, "--num-envs"),
    (args.train_envs, "--train-envs"),
    (args.overhead_envs, "--overhead-envs"),
  ):
    _size_list(text, [], flag)


def run(args: argparse.Namespace) -> int:
  global TIMING_LOCK
  check_args(args)
  TIMING_LOCK = args.timing_lock
  if args.jobs > 1:  # the --jobs driver sits above this module (impjax.bench_cli)
    raise SystemExit("impjax bench: --jobs runs through `impjax bench` (impjax.bench_cli)")

  import jax
  import numpy as np
  from tqdm import tqdm

  import envs_mjx

  overrides, tasks, sizes, device = start(args)
  overhead_sizes = set(_size_list(args.overhead_envs, sizes, "--overhead-envs"))
  rows: list[dict[str, Any]] = [guard_row()]

  controlled = args.backend == "c"
  configs = [(t, n) for t in tasks for n in sizes]
  bar = tqdm(configs, desc="bench", unit="cfg", file=sys.stderr)
  oom_from: dict[str, int] = {}
  envs: dict[str, tuple] = {}
  c_envs: dict[str, tuple] = {}
  for task, n in bar:
    if task in oom_from and n >= oom_from[task]:
      continue
    bar.set_postfix_str(f"{task} x{n}")
    if task not in envs:
      env = envs_mjx.make(task, **overrides)
      reset = jax.jit(jax.vmap(env.reset))
      t = time.perf_counter()
      base = _block(reset(jax.random.split(jax.random.PRNGKey(args.seed), NUM_DISTINCT_RESETS)))
      reset_s = time.perf_counter() - t
      envs[task] = (env, base, reset_s)
      if args.save_reset is not None:  # the --jobs parent times MuJoCo C from these states
        np.savez(args.save_reset, qpos=np.asarray(base.data.qpos), qvel=np.asarray(base.data.qvel))
      if not args.no_c:
        r = bench_c_step(env, _tile(base, 1), args)
        rows.append(_row(task, "mujoco-c", 1, **r))
    env, base, reset_s = envs[task]
    states = _tile(base, n)
    try:
      bar.set_postfix_str(f"{task} x{n}: mjx control/primitive")
      r = bench_mjx(env, states, n, args)
      r["reset_compile_s"] = reset_s
      rows.append(_row(task, "mjx", n, n_substeps=env.n_substeps, steps=args.steps, **r))
      if controlled:
        for backend, name in (("mjx", "mjx-controlled"), ("c", "c")):
          bar.set_postfix_str(f"{task} x{n}: {name}")
          r = bench_controlled(env, states, n, args, backend)
          rows.append(_row(task, name, n, n_substeps=env.n_substeps, steps=args.steps, **r))
        bar.set_postfix_str(f"{task} x{n}: env control_step, backend c")
        if task not in c_envs:
          env_c = envs_mjx.make(task, **{**overrides, "backend": "c"})
          keys = jax.random.split(jax.random.PRNGKey(args.seed), NUM_DISTINCT_RESETS)
          c_envs[task] = (env_c, _block(jax.jit(jax.vmap(env_c.reset))(keys)))
        env_c, base_c = c_envs[task]
        r = bench_mjx(env_c, _tile(base_c, n), n, argparse.Namespace(**{**vars(args),
                      "no_primitive": True}))  # fmt: skip
        rows.append(_row(task, "c-env", n, n_substeps=env.n_substeps, steps=args.steps, **r))
      if n in overhead_sizes:
        bar.set_postfix_str(f"{task} x{n}: raw mjx.step")
        rows.append(_row(task, "mjx-raw", n, **bench_mjx_raw(env, states, n, args)))
      if n in overhead_sizes and env.config.backend == "mjx":
        bar.set_postfix_str(f"{task} x{n}: mjx.step replaying the env's controls")
        rows.append(_row(task, "mjx-replay", n, **bench_mjx_replay(env, states, n, args)))
      if not args.no_c:
        bar.set_postfix_str(f"{task} x{n}: mujoco.rollout")
        rows.append(_row(task, "mujoco-c-rollout", n, **bench_c_rollout(env, states, n, args)))
    except Exception as e:  # out of memory: record, and skip larger batches of this task
      if not _is_oom(e):
        raise
      oom_from[task] = n
      tqdm.write(f"{task} x{n}: out of memory ({str(e).splitlines()[0][:120]}); skipping larger")
      rows.append(_row(task, "mjx", n, error="out of memory"))
    save_json(args.json, device, overrides, rows, complete=False)
  bar.close()

  train_sizes = train_batch_sizes(args, sizes)
  for task in tasks if train_sizes else []:
    env = envs[task][0] if task in envs else envs_mjx.make(task, **overrides)
    if not args.no_sac:
      tqdm.write(f"{task}: SAC updates")
      rows.append(_row(task, "sac", 0, **bench_sac_updates(env, args)))
    for n in train_sizes:
      if task in oom_from and n >= oom_from[task]:
        continue
      tqdm.write(f"{task} x{n}: end-to-end training")
      try:
        rows.append(_row(task, "train", n, **bench_training(env, n, args)))
      except Exception as e:
        if not _is_oom(e):
          raise
        rows.append(_row(task, "train", n, error="out of memory"))
      save_json(args.json, device, overrides, rows, complete=False)

  return finish(args, device, overrides, rows)


def finish(
  args: argparse.Namespace, device: str, overrides: dict, rows: list[dict], complete: bool = True
) -> int:
  """Ratios, the tables, the figure and the JSON (``complete`` unless some rows are missing)."""
  annotate_ratios(rows)
  print()
  print_table(rows)
  print_learner_table(rows)
  plot = args.plot or (args.json.with_suffix(".png") if args.json is not None else None)
  if plot is not None:
    plot_throughput(rows, plot, device)
    print(f"wrote {plot}")
  if args.json is not None:
    save_json(args.json, device, overrides, rows, complete=complete)
    print(f"wrote {args.json}")
  return 0


def main(argv: list[str] | None = None) -> int:
  parser = argparse.ArgumentParser(prog="impjax bench", description=__doc__.splitlines()[0])
  add_arguments(parser)
  return run(parser.parse_args(argv))


if __name__ == "__main__":
  sys.exit(main())

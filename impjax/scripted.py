"""Scripted solutions: a fixed primitive sequence per task, parameters from the reset state.

Each task's script is a list of ``(primitive, params_fn, stiffness)`` steps; ``params_fn`` maps
the current batched state to the primitive's position parameters in world units (positions,
deltas, yaw), which are normalised here into MAPLE's action layout. Parameters come from the
reset state's object positions (and, for Wipe, the stain markers); a few steps also read the
current end-effector position so that consecutive wiping strokes chain without re-lifting.
The batch runs with ``jax.vmap(env.step)`` (one primitive call per step, :func:`run_script`) or,
with ``--driver control``, with ``jax.vmap(env.control_step)`` (:class:`ScriptPolicy` and
:func:`rollout_control`: an env starts its next call as soon as its last one finished; the same
driver runs random policies, learned ones and the renderer).

A library module (``impjax render --scripted`` uses it); ``python -m experiments.scripted --task
door --num-envs 32`` is its script.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np

from envs_mjx.cleanup import BIN_XY, JELLO_HALF, TARGET_XY
from envs_mjx.wipe import NUM_MARKERS
from impjax import _xla_flags  # noqa: F401  (sets XLA_FLAGS before JAX starts a backend)
from impjax.primitives import POSITION_PARAM_DIM, PRIMITIVE_NAMES

Params = Callable[[object, object], np.ndarray]  # (env, batched state) -> (B, n_params)


@dataclasses.dataclass(frozen=True)
class Call:
  """One primitive call of a script."""

  primitive: str
  params: Params | None = None  # world-unit parameters; None for the gripper primitives
  # (Kx, Ky, Kz, Kpsi) in 1/s^2, or a (B, 4) array for per-env values.
  stiffness: tuple[float, float, float, float] | np.ndarray = (150.0, 150.0, 150.0, 150.0)


# ---- action encoding ---------------------------------------------------------------------------
def _to_unit(x: np.ndarray, low, high) -> np.ndarray:
  low, high = np.asarray(low), np.asarray(high)
  return np.clip(2.0 * (x - low) / (high - low) - 1.0, -1.0, 1.0)


def encode(
  env,
  primitive: str,
  params: np.ndarray | None,
  stiffness,
  batch: int,
  origin: np.ndarray | None = None,
) -> np.ndarray:
  """World-unit parameters -> a batch of MAPLE-layout actions for ``env``.

  ``origin`` ``(batch, 3)``: each env's primitive-frame origin (:func:`primitive_origins`);
  positions are shifted into that frame (default: the world frame)."""
  cfg = env.config.primitives
  ctrl = env.config.controller
  pid = PRIMITIVE_NAMES.index(primitive)
  local = env.primitive_names.index(primitive)
  action = np.full((batch, env.action_size), -1.0, np.float32)
  action[:, local] = 1.0
  n = POSITION_PARAM_DIM[pid]
  unit = np.zeros((batch, n), np.float32)
  if n:
    p = np.array(params, np.float32).reshape(batch, n)
    if origin is not None and primitive != "atomic":
      p[:, :3] -= np.asarray(origin, np.float32)
    if primitive == "atomic":
      unit = np.clip(p / cfg.atomic_delta_scale, -1, 1)
    elif primitive in ("reach", "reach_osc"):
      unit = _to_unit(p, *cfg.xyz_bounds)
    elif primitive == "grasp":
      unit[:, :3] = _to_unit(p[:, :3], *cfg.grasp_push_xyz_bounds)
      unit[:, 3] = np.clip(p[:, 3] / cfg.yaw_range, -1, 1)
    elif primitive == "push":
      unit[:, :3] = _to_unit(p[:, :3], *cfg.grasp_push_xyz_bounds)
      unit[:, 3:] = np.clip(p[:, 3:] / np.asarray(cfg.push_delta_scale), -1, 1)
  rest = env.num_primitives
  action[:, rest : rest + n] = unit
  if env.method.stiffness_action:
    k = np.broadcast_to(np.asarray(stiffness, np.float32), (batch, 4))
    action[:, rest + n : rest + n + 4] = _to_unit(k, ctrl.k_min, ctrl.k_max)
  action[:, rest + n + (4 if env.method.stiffness_action else 0) :] = 0.0
  return action


# ---- helpers on batched states -----------------------------------------------------------------
def _np(x) -> np.ndarray:
  return np.array(jax.device_get(x))  # a writable host copy


def primitive_origins(env, states) -> np.ndarray:
  """``(batch, 3)`` origins of the envs' primitive frames (``env.primitive_origin``)."""
  return _np(jax.vmap(env.primitive_origin)(states.info))


def ee_pos(env, state) -> np.ndarray:
  return _np(state.data.site_xpos[:, env._site])


def _yaw_mod(yaw: np.ndarray, period: float) -> np.ndarray:
  """Yaw folded into [-period/2, period/2) (a gripper or box symmetric under ``period``)."""
  return (yaw + period / 2) % period - period / 2


def _quat_yaw(quat: np.ndarray) -> np.ndarray:
  w, x, y, z = quat[..., 0], quat[..., 1], quat[..., 2], quat[..., 3]
  return np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


# ---- Lift ----------------------------------------------------------------------------------------
def lift_script(env) -> list[Call]:
  def grasp(e, s):
    cube = _np(s.data.xpos[:, e._cube_body])
    yaw = _yaw_mod(_quat_yaw(_np(s.data.xquat[:, e._cube_body])), np.pi / 2)
    return np.concatenate([cube, yaw[:, None]], -1)

  def up(e, s):
    p = ee_pos(e, s)
    p[:, 2] = 1.08
    return p

  stiff = (300.0, 300.0, 300.0, 150.0)
  return [Call("grasp", grasp, stiff), Call("reach", up, stiff), Call("reach", up, stiff)]


# ---- Door ----------------------------------------------------------------------------------------
def door_script(env) -> list[Call]:
  turn = 0.75  # rad of lever turn (the latch releases at 0.35)

  def _grip(e, s, hinge, lever):
    pos, yaw = s.info["door_pos"], s.info["door_yaw"]
    fn = jax.vmap(lambda p, y: e.grip_point(p, y, jnp.float32(hinge), jnp.float32(lever)))
    return _np(fn(pos, yaw))

  def grasp(e, s):
    # Fingers close across the lever bar: hand y axis perpendicular to the bar.
    yaw = _np(s.info["door_yaw"]) + np.pi / 2
    return np.concatenate([_grip(e, s, 0.0, 0.0), yaw[:, None]], -1)

  def arc(hinge, lever):
    return lambda e, s: _grip(e, s, hinge, lever)

  soft_yaw = (200.0, 200.0, 200.0, 20.0)  # compliant in yaw: the lever turns the hand
  return [
    Call("grasp", grasp, (300.0, 300.0, 300.0, 150.0)),
    Call("reach_osc", arc(0.0, turn), soft_yaw),
    Call("reach_osc", arc(0.35, turn), soft_yaw),
    Call("reach_osc", arc(0.75, turn), soft_yaw),
    Call("reach_osc", arc(1.05, turn), soft_yaw),
  ]


# ---- Wipe ----------------------------------------------------------------------------------------
WIPE_PRESS = 0.010  # m below the table top the stroke aims at: presses with ~Lambda K_z 1 cm


def _stroke(ee: np.ndarray, end_xy: np.ndarray, table_z: np.ndarray) -> np.ndarray:
  """Push parameters for a pressed stroke from the tool's position to ``end_xy``."""
  src = np.concatenate([ee[:, :2], (table_z + 0.005)[:, None]], -1)
  dz = np.full((ee.shape[0], 1), -0.005 - WIPE_PRESS)
  return np.concatenate([src, np.concatenate([end_xy - ee[:, :2], dz], -1)], -1)


def wipe_script(env, chunk: int = 15, mop_up: int = 6) -> list[Call]:
  """Reach the path's start, stroke along the path in chunks, then stroke to what is left."""

  def start(e, s):
    m, z = _np(s.info["markers"]), _np(s.info["table_z"])
    return np.concatenate([m[:, 0, :2], (z + 0.04)[:, None]], -1)

  def along(j):
    def fn(e, s):
      m = _np(s.info["markers"])
      end = m[:, min((j + 1) * chunk, m.shape[1] - 1), :2]
      return _stroke(ee_pos(e, s), end, _np(s.info["table_z"]))

    return fn

  def nearest_left(e, s):
    ee, m, alive = ee_pos(e, s), _np(s.info["markers"]), _np(s.info["alive"])
    d = np.linalg.norm(m[..., :2] - ee[:, None, :2], axis=-1) + 1e3 * (alive <= 0)
    end = m[np.arange(m.shape[0]), np.argmin(d, -1), :2]
    end = np.where(alive.sum(-1, keepdims=True) > 0, end, ee[:, :2])
    return _stroke(ee, end, _np(s.info["table_z"]))

  # Stiff in xy to follow the path, soft in z: the press force is ~Lambda_z K_z 1.5 cm.
  stiff = (250.0, 250.0, 60.0, 150.0)
  calls = [Call("reach", start, (250.0, 250.0, 100.0, 150.0))]
  calls += [Call("push", along(j), stiff) for j in range(-(-(NUM_MARKERS - 1) // chunk))]
  calls += [Call("push", nearest_left, stiff) for _ in range(mop_up)]
  return calls


# ---- Cleanup -------------------------------------------------------------------------------------
def cleanup_script(env) -> list[Call]:
  """Can into the box (grasp, reach above the box, open), then two pushes of the jello box."""

  def grasp_can(e, s):
    can = _np(s.data.xpos[:, e._can_body])
    # Fingers across the can's narrow (local y) side: gripper yaw = can yaw (mod pi).
    yaw = _yaw_mod(_quat_yaw(_np(s.data.xquat[:, e._can_body])), np.pi)
    return np.concatenate([can, yaw[:, None]], -1)

  def over_bin(e, s):
    z = _np(s.info["table_z"])
    return np.stack([np.full_like(z, BIN_XY[0]), np.full_like(z, BIN_XY[1]), z + 0.15], -1)

  def push_jello(frac: float):
    def fn(e, s):
      p = _np(s.data.xpos[:, e._jello_body])[:, :2]
      yaw = _quat_yaw(_np(s.data.xquat[:, e._jello_body]))
      v = np.asarray(TARGET_XY) - p
      dist = np.linalg.norm(v, axis=-1, keepdims=True)
      u = v / np.maximum(dist, 1e-6)
      # The box's half extent along the push direction, in its own frame.
      c, s_ = np.cos(yaw), np.sin(yaw)
      ext = np.abs(JELLO_HALF[0] * (c * u[:, 0] + s_ * u[:, 1])) + np.abs(
        JELLO_HALF[1] * (-s_ * u[:, 0] + c * u[:, 1])
      )
      clearance = 0.03  # between the pads' centre and the box face at the start
      src = p - u * (ext + clearance)[:, None]
      travel = frac * dist + clearance - 0.009  # the pads are ~9 mm thick about the EE site
      z = (_np(s.info["table_z"]) + 0.015)[:, None]
      delta = np.concatenate([u * travel, np.zeros_like(z)], -1)
      return np.concatenate([src, z, delta], -1)

    return fn

  stiff = (300.0, 300.0, 300.0, 150.0)
  return [
    Call("grasp", grasp_can, stiff),
    Call("reach", over_bin, stiff),
    Call("open", None, stiff),
    Call("push", push_jello(0.6), (250.0, 250.0, 250.0, 150.0)),
    Call("push", push_jello(1.0), (250.0, 250.0, 250.0, 150.0)),
  ]


SCRIPTS: dict[str, Callable[[object], list[Call]]] = {
  "lift": lift_script,
  "door": door_script,
  "wipe": wipe_script,
  "cleanup": cleanup_script,
}


# ---- running -------------------------------------------------------------------------------------
def run_script(env, states, script: list[Call], step_fn=None, log: bool = False):
  """Runs ``script`` on a batch of states with ``step_fn`` (default ``jit(vmap(env.step))``)."""
  step_fn = step_fn or jax.jit(jax.vmap(env.step))
  batch = states.obs.shape[0]
  for i, call in enumerate(script):
    params = call.params(env, states) if call.params is not None else None
    origin = primitive_origins(env, states)
    action = encode(env, call.primitive, params, call.stiffness, batch, origin)
    states = step_fn(states, jnp.asarray(action))
    if log:
      succ = float(np.mean(_np(states.metrics["success"])))
      steps = float(np.mean(_np(states.info["steps"])))
      stages = jax.vmap(env.task_stages)(states)
      reached = ", ".join(f"{k} {np.mean(_np(v)):.2f}" for k, v in stages.items())
      print(f"  call {i} {call.primitive:9s} success {succ:.2f} mean steps {steps:.0f} {reached}")
  return states


class ScriptPolicy:
  """A script as a per-control-step policy: each env moves to its next call when it needs one.

  Same primitive sequence as :func:`run_script`, but an env whose primitive finished starts its
  next call at once instead of waiting for the batch, so the batch runs ``jit(vmap(
  env.control_step))`` only (no whole-call ``step``). After its script an env holds still
  (zero atomic steps).
  """

  def __init__(self, env, script: list[Call]):
    self.env, self.script = env, script
    self.index: np.ndarray | None = None

  def __call__(self, states, needs: np.ndarray) -> np.ndarray:
    env, batch = self.env, needs.shape[0]
    if self.index is None:
      self.index = np.zeros(batch, int)
    hold = encode(env, "atomic", np.zeros((batch, 3)), (150.0,) * 4, batch)
    actions = hold.copy()
    origin = primitive_origins(env, states)
    for k in np.unique(self.index[needs]):
      if k >= len(self.script):
        continue
      call = self.script[k]
      params = call.params(env, states) if call.params is not None else None
      sel = needs & (self.index == k)
      actions[sel] = encode(env, call.primitive, params, call.stiffness, batch, origin)[sel]
    self.index = self.index + needs
    return actions

  def finished(self, needs: np.ndarray) -> bool:
    return self.index is not None and bool(np.all(needs & (self.index >= len(self.script))))


def random_policy(env, rng: np.random.Generator):
  """Uniform random MAPLE-layout actions (every call a fresh draw)."""

  def policy(states, needs: np.ndarray) -> np.ndarray:
    return rng.uniform(-1.0, 1.0, (needs.shape[0], env.action_size)).astype(np.float32)

  return policy


def rollout_control(
  env,
  states,
  policy,
  control_fn=None,
  max_steps: int | None = None,
  on_step: Callable[[object], None] | None = None,
):
  """Runs ``policy(states, needs_action) -> actions`` with one ``control_fn`` call per control
  step (default ``jit(vmap(env.control_step))``), for at most ``max_steps`` (the horizon), or
  until a :class:`ScriptPolicy` has finished everywhere."""
  control_fn = control_fn or jax.jit(jax.vmap(env.control_step))
  for _ in range(max_steps or env.config.horizon):
    needs = _np(states.info["needs_action"]).astype(bool)
    if isinstance(policy, ScriptPolicy) and policy.finished(needs):
      break
    states = control_fn(states, jnp.asarray(policy(states, needs)))
    if on_step is not None:
      on_step(states)
  return states

"""MuJoCo C physics under the impedance controller, inside ``jit``: a CPU physics backend.

Why: on CPU, MJX-JAX is 10-20x slower per env than MuJoCo C (docs/benchmarks.md), while on GPU
MJX is the backend. Open-loop ``mujoco.rollout`` cannot run the impedance law, which needs fresh
kinematics every substep, so each physics substep here is two ``jax.pure_callback`` calls
(``vmap_method='broadcast_all'``: a batch is one host call) around the controller in JAX:

1. ``sense``: set the state, ``mj_step1`` -> EE pose, site Jacobians, arm mass matrix, bias
   forces, joint positions and velocities;
2. ``tau = operational_space_torque(...)``: the same pure function the MJX env uses;
3. ``act``: set the state and ``ctrl``, ``mj_step`` -> the next state, arm joint velocities and
   the robot-environment contact normal force.

The C state travels through JAX as the bytes of MuJoCo's float64 integration state
(``mjSTATE_INTEGRATION``) viewed as ``uint32``, so no x64 mode is needed and stepping matches a
plain ``mj_step1``/``mj_step2`` loop driven by the same torques. Both callbacks are pure (state
in, state out), so the functions vmap, scan and jit like any other; there is no autodiff and
each callback is a host round-trip. ``mj_step1`` runs twice per substep (once in ``sense``,
once inside ``mj_step``): the price of keeping no hidden per-env state on the host.

The state spec (``mjSTATE_INTEGRATION``) includes ``mjSTATE_WARMSTART``: every env's solver
warmstart travels in its own state, so no env's warmstart leaks into another's step and results
do not depend on batch order. Per-env model fields (``model_fields``: the env's randomised
``geom_pos``, ``geom_friction``, ...) and ``eq_active`` are callback inputs too, written into
the C model / data before each env's step (one model copy per host thread).

In the env: ``envs_mjx.make(task, backend="c")`` runs the physics of every control step here
(:meth:`CPhysics.env_substeps`, with the env's per-substep gripper ramp) and builds the
``mjx.Data`` the tasks read with one ``mjx.forward`` (at the last substep's start state, then
the final qpos/qvel: the layout MJX's own step leaves); the per-env C state lives in
``state.info["c_state"]``. ``impjax bench --backend c`` times both the controlled
physics alone and the env's ``control_step`` against MJX. A C step that MuJoCo flags as
unstable (bad qpos/qvel/qacc: MuJoCo C would silently reset the data) comes back as NaN, so the
env's instability guard sees it.
"""

from __future__ import annotations

import copy
import threading
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from envs_mjx.panda import FINGER_OPEN, HOME_QPOS, TORQUE_LIMIT
from impjax.control import consumed_energy, operational_space_torque, yaw_of, yaw_rotation

STATE_SPEC = mujoco.mjtState.mjSTATE_INTEGRATION  # includes mjSTATE_WARMSTART and EQ_ACTIVE
# Warnings after which MuJoCo C resets the data instead of stepping (reported as NaN here).
_BAD_WARNINGS = np.array(
  [
    int(w)
    for w in (
      mujoco.mjtWarning.mjWARN_BADQPOS,
      mujoco.mjtWarning.mjWARN_BADQVEL,
      mujoco.mjtWarning.mjWARN_BADQACC,
    )
  ]
)


def allow_frame_writes(m: mujoco.MjModel, fields: tuple[str, ...]) -> None:
  """Lets run-time writes of frame fields take effect in ``m``, as they do in MJX.

  The compiler's ``*_sameframe`` flags make kinematics copy the body frame for a geom or site
  at the body origin (e.g. the table-top plane), ignoring a later ``geom_pos``; and the
  midphase's per-body BVH boxes are built from the compiled ``geom_pos``, so moved geoms (the
  table, the bin walls) could fall outside them. MJX uses neither.
  """
  for kind in ("geom", "site"):
    if f"{kind}_pos" in fields or f"{kind}_quat" in fields:
      getattr(m, f"{kind}_sameframe")[:] = 0
  if "body_ipos" in fields or "body_iquat" in fields:
    m.body_sameframe[:] = 0
  if "geom_pos" in fields or "geom_quat" in fields:
    m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_MIDPHASE)


class CPhysics:
  """Controlled MuJoCo C physics for a ``PandaPrimitiveEnv`` (same model, indices and gains).

  Args:
    env: the MJX env whose ``mj_model``, controller config and index tables are used.
    nthread: host threads per callback (envs split in chunks). Default 1: the per-env loop is
      Python-bound (GIL), and on a 2-core machine 2 threads measured 2-3x slower than 1.
    model_fields: ``MjModel`` field names that vary per env (the env's randomised model); the
      callbacks then take their per-env values (``fields`` of :meth:`env_substeps`) and write
      them into the thread's C model before stepping each env.
  """

  def __init__(self, env: Any, nthread: int = 1, model_fields: tuple[str, ...] = ()):
    self.env = env
    self.model = env.mj_model
    m = self.model
    self.nthread = max(1, int(nthread))
    self.model_fields = tuple(model_fields)
    # Per-thread model copies: per-env fields are written into them, and env.mj_model stays
    # untouched for everyone else (renderer, MuJoCo C baselines).
    self._models = [copy.deepcopy(m) for _ in range(self.nthread)]
    for mt in self._models:
      allow_frame_writes(mt, self.model_fields)
    self._datas = [mujoco.MjData(mt) for mt in self._models]
    self._views = [[getattr(mt, f) for f in self.model_fields] for mt in self._models]
    self._warnings = [d.warning.number for d in self._datas]  # live views of the counters
    self._pool = ThreadPoolExecutor(self.nthread) if self.nthread > 1 else None
    # XLA may run independent callbacks concurrently; they share the MjData scratch pool.
    self._lock = threading.Lock()
    self.nstate = mujoco.mj_stateSize(m, STATE_SPEC)
    self.site = env._site
    self.arm_dof = np.asarray(env._arm_dof)
    self.arm_qpos = np.asarray(env._arm_qpos)
    self.arm_act = np.asarray(env._arm_act)
    self.finger_act = np.asarray(env._finger_act)
    # Lookup tables (faster than np.isin per contact): is geom g a robot / force geom?
    self._is_robot = np.zeros(m.ngeom, bool)
    self._is_robot[np.asarray(env._robot_geoms, int)] = True
    self._is_force = np.zeros(m.ngeom, bool)
    self._is_force[np.asarray(env._force_geoms, int)] = True
    self._mass_idx = np.ix_(self.arm_dof, self.arm_dof)
    self.posture = np.asarray(HOME_QPOS, np.float32)
    self.torque_limit = np.asarray(TORQUE_LIMIT, np.float32)
    self.finger_open = float(FINGER_OPEN)
    self.n_substeps = env.n_substeps
    self.sim_dt = env.config.sim_dt
    n = len(self.arm_dof)
    f32 = jnp.float32
    self._sense_shapes = {
      "pos": jax.ShapeDtypeStruct((3,), f32),
      "rot": jax.ShapeDtypeStruct((3, 3), f32),
      "jacp": jax.ShapeDtypeStruct((3, n), f32),
      "jacr": jax.ShapeDtypeStruct((3, n), f32),
      "mass": jax.ShapeDtypeStruct((n, n), f32),
      "bias": jax.ShapeDtypeStruct((n,), f32),
      "q": jax.ShapeDtypeStruct((n,), f32),
      "qvel": jax.ShapeDtypeStruct((n,), f32),
    }

  # ---- state conversion (host side) -----------------------------------------------------------
  def state_from_qpos_qvel(
    self, qpos: np.ndarray, qvel: np.ndarray, ctrl: np.ndarray
  ) -> np.ndarray:
    """(B, nq), (B, nv), (B, nu) -> (B, 2 * nstate) uint32 C states (after ``mj_forward``)."""
    qpos, qvel, ctrl = (np.atleast_2d(np.asarray(x, np.float64)) for x in (qpos, qvel, ctrl))
    m, d = self.model, mujoco.MjData(self.model)  # own scratch: may run beside a callback
    out = np.zeros((qpos.shape[0], self.nstate))
    for i in range(qpos.shape[0]):
      mujoco.mj_resetData(m, d)
      d.qpos[:], d.qvel[:], d.ctrl[:] = qpos[i], qvel[i], ctrl[i]
      mujoco.mj_forward(m, d)
      mujoco.mj_getState(m, d, out[i], STATE_SPEC)
    return out.view(np.uint32)

  def qpos_qvel(self, state: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Host-side view of (B, 2 * nstate) uint32 states as qpos (B, nq) and qvel (B, nv)."""
    s = np.ascontiguousarray(np.asarray(state)).view(np.float64)
    m = self.model
    return s[:, 1 : 1 + m.nq], s[:, 1 + m.nq : 1 + m.nq + m.nv]  # layout: time, qpos, qvel, ...

  # ---- host callbacks ---------------------------------------------------------------------------
  def _map(self, fn, batch: int) -> None:
    """Runs ``fn(thread, start, stop)`` over contiguous chunks of the batch, one per thread."""
    with self._lock:
      if self._pool is None or batch < 2 * self.nthread:
        fn(0, 0, batch)
        return
      bounds = np.linspace(0, batch, self.nthread + 1).astype(int)
      futures = [self._pool.submit(fn, t, bounds[t], bounds[t + 1]) for t in range(self.nthread)]
      for f in futures:
        f.result()

  @staticmethod
  def _flat(x: np.ndarray | None, lead: tuple[int, ...], dtype=None) -> np.ndarray | None:
    """Host input -> (B, ...) with the batch dims of ``lead`` merged (broadcast_all)."""
    if x is None:
      return None
    x = np.asarray(x, dtype)
    return x.reshape(int(np.prod(lead, dtype=int)), *x.shape[len(lead) :])

  def _load(self, t: int, i: int, states, eq, fields) -> mujoco.MjData:
    """Env ``i`` into thread ``t``'s model and data: its model fields, state and eq_active."""
    m, d = self._models[t], self._datas[t]
    for view, f in zip(self._views[t], fields, strict=True):
      view[...] = f[i]
    mujoco.mj_setState(m, d, states[i], STATE_SPEC)
    if eq is not None:
      d.eq_active[:] = eq[i]
    return d

  def _init_host(self, qpos: np.ndarray, qvel: np.ndarray, ctrl: np.ndarray) -> np.ndarray:
    lead = qpos.shape[:-1]
    out = self.state_from_qpos_qvel(
      qpos.reshape(-1, qpos.shape[-1]), qvel.reshape(-1, qvel.shape[-1]),
      ctrl.reshape(-1, ctrl.shape[-1]),
    )  # fmt: skip
    return out.reshape(*lead, out.shape[-1])

  def _sense_host(self, state: np.ndarray, eq=None, *fields) -> dict[str, np.ndarray]:
    lead = state.shape[:-1]
    states = np.ascontiguousarray(self._flat(state, lead)).view(np.float64)
    eq = self._flat(eq, lead, np.uint8)
    fields = [self._flat(f, lead, np.float64) for f in fields]
    b = states.shape[0]
    out = {k: np.zeros((b, *v.shape), np.float32) for k, v in self._sense_shapes.items()}
    dof = self.arm_dof

    def work(t, lo, hi):
      m = self._models[t]
      jacp, jacr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
      full = np.zeros((m.nv, m.nv))
      for i in range(lo, hi):
        d = self._load(t, i, states, eq, fields)
        mujoco.mj_step1(m, d)
        mujoco.mj_jacSite(m, d, jacp, jacr, self.site)
        mujoco.mj_fullM(m, d, full)
        out["pos"][i] = d.site_xpos[self.site]
        out["rot"][i] = d.site_xmat[self.site].reshape(3, 3)
        out["jacp"][i] = jacp[:, dof]
        out["jacr"][i] = jacr[:, dof]
        out["mass"][i] = full[self._mass_idx]
        out["bias"][i] = d.qfrc_bias[dof]
        out["q"][i] = d.qpos[self.arm_qpos]
        out["qvel"][i] = d.qvel[dof]

    self._map(work, b)
    return {k: v.reshape(*lead, *v.shape[1:]) for k, v in out.items()}

  def _act_host(self, state: np.ndarray, ctrl: np.ndarray, eq=None, *fields) -> tuple:
    lead = state.shape[:-1]
    states = np.ascontiguousarray(self._flat(state, lead)).view(np.float64)
    ctrls = self._flat(ctrl, lead, np.float64)
    eq = self._flat(eq, lead, np.uint8)
    fields = [self._flat(f, lead, np.float64) for f in fields]
    b = states.shape[0]
    m0 = self.model
    new = np.zeros_like(states)
    qpos = np.zeros((b, m0.nq), np.float32)
    qvel = np.zeros((b, m0.nv), np.float32)
    force = np.zeros((b,), np.float32)

    def work(t, lo, hi):
      m, warn = self._models[t], self._warnings[t]
      f6 = np.zeros(6)
      for i in range(lo, hi):
        d = self._load(t, i, states, eq, fields)
        d.ctrl[:] = ctrls[i]
        bad = warn[_BAD_WARNINGS].sum()
        mujoco.mj_step(m, d)
        mujoco.mj_getState(m, d, new[i], STATE_SPEC)
        if warn[_BAD_WARNINGS].sum() != bad:
          # MuJoCo reset this env's data: report NaN so the env's guard ends the episode.
          new[i, 1 : 1 + m.nq + m.nv] = np.nan
          qpos[i], qvel[i] = np.nan, np.nan
          continue
        qpos[i], qvel[i] = d.qpos, d.qvel
        if d.ncon:
          g = d.contact.geom
          r, f = self._is_robot[g], self._is_force[g]
          total = 0.0
          for c in np.flatnonzero((r[:, 0] & f[:, 1]) | (f[:, 0] & r[:, 1])):
            mujoco.mj_contactForce(m, d, int(c), f6)
            total += f6[0]
          force[i] = total

    self._map(work, b)
    return (
      new.view(np.uint32).reshape(*lead, -1),
      qpos.reshape(*lead, -1),
      qvel.reshape(*lead, -1),
      force.reshape(lead),
    )

  # ---- JAX side ---------------------------------------------------------------------------------
  def _extras(self, eq_active, fields) -> list[jax.Array]:
    """Callback inputs after the state: ``[eq_active, *model fields]`` (or none)."""
    if fields is None:
      fields = {}
    if set(fields) != set(self.model_fields):
      raise ValueError(f"fields {sorted(fields)} != model_fields {sorted(self.model_fields)}")
    if not self.model_fields and eq_active is None:
      return []
    if eq_active is None:
      eq_active = jnp.asarray(self.model.eq_active0)
    return [eq_active.astype(jnp.uint8), *(fields[f] for f in self.model_fields)]

  def init_state(self, qpos: jax.Array, qvel: jax.Array, ctrl: jax.Array) -> jax.Array:
    """A C state from MJX qpos/qvel/ctrl, inside ``jit``/``vmap`` (the env's reset)."""
    shape = jax.ShapeDtypeStruct((2 * self.nstate,), jnp.uint32)
    return jax.pure_callback(self._init_host, shape, qpos, qvel, ctrl, vmap_method="broadcast_all")

  def sense(self, state: jax.Array, eq_active=None, fields=None) -> dict[str, jax.Array]:
    extras = self._extras(eq_active, fields)
    return jax.pure_callback(
      self._sense_host, self._sense_shapes, state, *extras, vmap_method="broadcast_all"
    )

  def act(
    self, state: jax.Array, ctrl: jax.Array, eq_active=None, fields=None
  ) -> tuple[jax.Array, jax.Array, jax.Array, jax.Array]:
    """``mj_step`` with ``ctrl``: (next state, qpos, qvel, robot-environment contact force)."""
    m = self.model
    shapes = (
      jax.ShapeDtypeStruct(state.shape, jnp.uint32),
      jax.ShapeDtypeStruct((m.nq,), jnp.float32),
      jax.ShapeDtypeStruct((m.nv,), jnp.float32),
      jax.ShapeDtypeStruct((), jnp.float32),
    )
    extras = self._extras(eq_active, fields)
    return jax.pure_callback(
      self._act_host, shapes, state, ctrl, *extras, vmap_method="broadcast_all"
    )

  def torque(self, s: dict[str, jax.Array], setpoint, setpoint_yaw, stiffness) -> jax.Array:
    """The env's impedance law (``PandaPrimitiveEnv.arm_torque``) on the C readouts."""
    ctrl = self.env.config.controller
    return operational_space_torque(
      jacp=s["jacp"],
      jacr=s["jacr"],
      mass_matrix=s["mass"],
      bias=s["bias"],
      q=s["q"],
      qvel=s["qvel"],
      pos=s["pos"],
      rot=s["rot"],
      target_pos=setpoint,
      target_rot=yaw_rotation(setpoint_yaw),
      stiffness_pos=stiffness[:3],
      stiffness_rot=jnp.array([ctrl.k_roll_pitch, ctrl.k_roll_pitch, stiffness[3]]),
      damping_ratio=ctrl.damping_ratio,
      posture=jnp.asarray(self.posture),
      nullspace_kp=ctrl.nullspace_kp,
      torque_limit=jnp.asarray(self.torque_limit),
      inverse=ctrl.inverse,
    )

  def substep(
    self, state, setpoint, setpoint_yaw, stiffness, grip, eq_active=None, fields=None
  ) -> tuple[jax.Array, ...]:
    """One controlled physics substep; returns (state, ctrl, qpos, qvel, contact force)."""
    tau = self.torque(self.sense(state, eq_active, fields), setpoint, setpoint_yaw, stiffness)
    ctrl = jnp.zeros(self.model.nu).at[self.arm_act].set(tau).at[self.finger_act].set(grip)
    state, qpos, qvel, force = self.act(state, ctrl, eq_active, fields)
    return state, ctrl, qpos, qvel, force

  def env_substeps(
    self, state: jax.Array, setpoint: jax.Array, setpoint_yaw: jax.Array, stiffness: jax.Array,
    grip: jax.Array, grip_step: jax.Array | float = 0.0, eq_active: jax.Array | None = None,
    fields: dict[str, jax.Array] | None = None, qpos: jax.Array | None = None,
    qvel: jax.Array | None = None,
  ) -> dict[str, jax.Array]:  # fmt: skip
    """``n_substeps`` controlled substeps: the physics of one env control step.

    The gripper ramps as in the MJX env: every substep ``grip = clip(grip - grip_step, 0,
    FINGER_OPEN)`` before the controller runs. ``qpos``/``qvel``: the start state's (float32,
    e.g. the env's ``data``), only used as ``qpos_prev``/``qvel_prev`` when ``n_substeps == 1``.

    Returns ``state``, ``qpos``/``qvel`` after the last substep and ``qpos_prev``/``qvel_prev``
    at its start (where the MJX step leaves its kinematics, contacts and efc forces), the last
    ``ctrl``, the final ``grip``, ``energy`` (sum_j |tau_j qd_j| dt, J) and ``fmax`` (max
    robot-environment contact normal force, N).
    """
    m = self.model
    arm_act, arm_dof = jnp.asarray(self.arm_act), jnp.asarray(self.arm_dof)

    def body(carry, _):
      s, g, energy, fmax, _, _, q, v, _ = carry
      g = jnp.clip(g - grip_step, 0.0, self.finger_open)
      s, c, q_next, v_next, force = self.substep(
        s, setpoint, setpoint_yaw, stiffness, g, eq_active, fields
      )
      energy = energy + consumed_energy(c[arm_act], v_next[arm_dof], self.sim_dt)
      return (s, g, energy, jnp.maximum(fmax, force), q, v, q_next, v_next, c), None

    zero = jnp.zeros((), jnp.float32)
    q0 = jnp.zeros(m.nq) if qpos is None else jnp.asarray(qpos, jnp.float32)
    v0 = jnp.zeros(m.nv) if qvel is None else jnp.asarray(qvel, jnp.float32)
    carry = (state, jnp.asarray(grip, jnp.float32), zero, zero, q0, v0, q0, v0, jnp.zeros(m.nu))
    (state, grip, energy, fmax, q_prev, v_prev, q, v, ctrl), _ = jax.lax.scan(
      body, carry, None, self.n_substeps
    )
    return dict(
      state=state, qpos=q, qvel=v, qpos_prev=q_prev, qvel_prev=v_prev, ctrl=ctrl, grip=grip,
      energy=energy, fmax=fmax,
    )  # fmt: skip

  def control_substeps(
    self, state: jax.Array, setpoint: jax.Array, setpoint_yaw: jax.Array, stiffness: jax.Array,
    grip: jax.Array,
  ) -> tuple[jax.Array, jax.Array, jax.Array]:  # fmt: skip
    """``n_substeps`` controlled substeps (one control step of physics) at a fixed ``grip``.

    Returns (state, consumed energy sum_j |tau_j qd_j| dt (J), max contact force (N)), the
    quantities the env's adaptive law and metrics use.
    """

    def body(carry, _):
      s, energy, fmax = carry
      s, c, _, qvel, force = self.substep(s, setpoint, setpoint_yaw, stiffness, grip)
      energy = energy + consumed_energy(c[self.arm_act], qvel[self.arm_dof], self.sim_dt)
      return (s, energy, jnp.maximum(fmax, force)), None

    zero = jnp.zeros((), jnp.float32)
    (state, energy, fmax), _ = jax.lax.scan(body, (state, zero, zero), None, self.n_substeps)
    return state, energy, fmax

  def ee_pose(self, state: jax.Array) -> tuple[jax.Array, jax.Array]:
    """EE position and yaw of a C state (one ``mj_step1`` readout)."""
    s = self.sense(state)
    return s["pos"], yaw_of(s["rot"])


__all__ = ["STATE_SPEC", "CPhysics", "allow_frame_writes"]

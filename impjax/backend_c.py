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

Scope: this module provides the controlled physics (substeps with the controller). Plugging it
into ``PandaPrimitiveEnv.control_step`` would need a physics hook there; ``impjax bench
--backend c`` times it against the same loop in MJX.
"""

from __future__ import annotations

import threading
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from impjax.control import consumed_energy, operational_space_torque, yaw_of, yaw_rotation

STATE_SPEC = mujoco.mjtState.mjSTATE_INTEGRATION


class CPhysics:
  """Controlled MuJoCo C physics for a ``PandaPrimitiveEnv`` (same model, indices and gains).

  Args:
    env: the MJX env whose ``mj_model``, controller config and index tables are used.
    nthread: host threads per callback (envs split in chunks). Default 1: the per-env loop is
      Python-bound (GIL), and on a 2-core machine 2 threads measured 2-3x slower than 1.
  """

  def __init__(self, env: Any, nthread: int = 1):
    from envs_mjx.base import HOME_QPOS, TORQUE_LIMIT

    self.env = env
    self.model = env.mj_model
    m = self.model
    self.nthread = max(1, int(nthread))
    self._datas = [mujoco.MjData(m) for _ in range(self.nthread)]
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
    m, d = self.model, self._datas[0]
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
    """Runs ``fn(data, start, stop)`` over contiguous chunks of the batch, one per thread."""
    with self._lock:
      if self._pool is None or batch < 2 * self.nthread:
        fn(self._datas[0], 0, batch)
        return
      bounds = np.linspace(0, batch, self.nthread + 1).astype(int)
      futures = [
        self._pool.submit(fn, self._datas[t], bounds[t], bounds[t + 1]) for t in range(self.nthread)
      ]
      for f in futures:
        f.result()

  def _sense_host(self, state: np.ndarray) -> dict[str, np.ndarray]:
    lead = state.shape[:-1]
    states = np.ascontiguousarray(state.reshape(-1, state.shape[-1])).view(np.float64)
    b = states.shape[0]
    out = {k: np.zeros((b, *v.shape), np.float32) for k, v in self._sense_shapes.items()}
    m, dof = self.model, self.arm_dof

    def work(d, lo, hi):
      jacp, jacr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
      full = np.zeros((m.nv, m.nv))
      for i in range(lo, hi):
        mujoco.mj_setState(m, d, states[i], STATE_SPEC)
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

  def _act_host(self, state: np.ndarray, ctrl: np.ndarray) -> tuple[np.ndarray, ...]:
    lead = state.shape[:-1]
    states = np.ascontiguousarray(state.reshape(-1, state.shape[-1])).view(np.float64)
    ctrls = np.asarray(ctrl, np.float64).reshape(-1, ctrl.shape[-1])
    b = states.shape[0]
    new = np.zeros_like(states)
    qvel = np.zeros((b, len(self.arm_dof)), np.float32)
    force = np.zeros((b,), np.float32)
    m = self.model

    def work(d, lo, hi):
      f6 = np.zeros(6)
      for i in range(lo, hi):
        mujoco.mj_setState(m, d, states[i], STATE_SPEC)
        d.ctrl[:] = ctrls[i]
        mujoco.mj_step(m, d)
        mujoco.mj_getState(m, d, new[i], STATE_SPEC)
        qvel[i] = d.qvel[self.arm_dof]
        if d.ncon:
          g = d.contact.geom
          r, f = self._is_robot[g], self._is_force[g]
          total = 0.0
          for c in np.flatnonzero((r[:, 0] & f[:, 1]) | (f[:, 0] & r[:, 1])):
            mujoco.mj_contactForce(m, d, int(c), f6)
            total += f6[0]
          force[i] = total

    self._map(work, b)
    return new.view(np.uint32).reshape(*lead, -1), qvel.reshape(*lead, -1), force.reshape(lead)

  # ---- JAX side ---------------------------------------------------------------------------------
  def sense(self, state: jax.Array) -> dict[str, jax.Array]:
    return jax.pure_callback(
      self._sense_host, self._sense_shapes, state, vmap_method="broadcast_all"
    )

  def act(self, state: jax.Array, ctrl: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
    n = len(self.arm_dof)
    shapes = (
      jax.ShapeDtypeStruct(state.shape, jnp.uint32),
      jax.ShapeDtypeStruct((n,), jnp.float32),
      jax.ShapeDtypeStruct((), jnp.float32),
    )
    return jax.pure_callback(self._act_host, shapes, state, ctrl, vmap_method="broadcast_all")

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
    )

  def substep(self, state, setpoint, setpoint_yaw, stiffness, grip) -> tuple[jax.Array, ...]:
    """One controlled physics substep; returns (state, arm torque, arm qvel, contact force)."""
    tau = self.torque(self.sense(state), setpoint, setpoint_yaw, stiffness)
    ctrl = jnp.zeros(self.model.nu).at[self.arm_act].set(tau).at[self.finger_act].set(grip)
    state, qvel, force = self.act(state, ctrl)
    return state, tau, qvel, force

  def control_substeps(
    self, state: jax.Array, setpoint: jax.Array, setpoint_yaw: jax.Array, stiffness: jax.Array,
    grip: jax.Array,
  ) -> tuple[jax.Array, jax.Array, jax.Array]:  # fmt: skip
    """``n_substeps`` controlled substeps (one control step of physics).

    Returns (state, consumed energy sum_j |tau_j qd_j| dt (J), max contact force (N)), the
    quantities the env's adaptive law and metrics use.
    """

    def body(carry, _):
      s, energy, fmax = carry
      s, tau, qvel, force = self.substep(s, setpoint, setpoint_yaw, stiffness, grip)
      return (s, energy + consumed_energy(tau, qvel, self.sim_dt), jnp.maximum(fmax, force)), None

    zero = jnp.zeros((), jnp.float32)
    (state, energy, fmax), _ = jax.lax.scan(body, (state, zero, zero), None, self.n_substeps)
    return state, energy, fmax

  def ee_pose(self, state: jax.Array) -> tuple[jax.Array, jax.Array]:
    """EE position and yaw of a C state (one ``mj_step1`` readout)."""
    s = self.sense(state)
    return s["pos"], yaw_of(s["rot"])


__all__ = ["CPhysics", "STATE_SPEC"]

"""The exported runtime in closed loop with MuJoCo C: a stand-in for the real robot.

The runtime (``impjax.runtime``) gives a setpoint and a stiffness at 10 Hz; here a plain numpy
Cartesian impedance controller (the law of ``impjax/control/impedance.py``, as the robot's own
controller would run it) tracks them at the physics rate with ``mujoco.mj_step1``/``mj_step2``,
and the scene is reset with the task's randomisation (table height and friction, initial arm
posture, cube or door pose). No JAX program runs: a check that the exported chain, on its own,
does the task. ``closed_loop(export_dir, episodes)`` is the entry point.
"""

from __future__ import annotations

import dataclasses
import os
from typing import Any

import mujoco
import numpy as np

from envs_mjx import backend_c, panda
from envs_mjx.base import NOMINAL_TABLE_Z
from impjax.runtime import Command, RobotState, Runtime
from impjax.runtime import control as np_control

ASSETS = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "envs_mjx")


_EPS = 1e-6  # Tikhonov term of every inverse, as the JAX law's near-singular guard
_REG3, _REG6, _REG7 = (_EPS * np.eye(n) for n in (3, 6, 7))


@dataclasses.dataclass(frozen=True)
class LawConstants:
  """The export's controller constants, read from meta.json once (not at every substep)."""

  nullspace_kp: float
  home_qpos: np.ndarray
  torque_limit: np.ndarray

  @classmethod
  def from_meta(cls, meta: dict[str, Any]) -> LawConstants:
    return cls(
      float(meta["controller"]["nullspace_kp"]),
      np.asarray(meta["robot"]["home_qpos"], float),
      np.asarray(meta["robot"]["torque_limit"], float),
    )


def orientation_error(target_rot: np.ndarray, rot: np.ndarray) -> np.ndarray:
  """``0.5 sum_i rot[:, i] x target_rot[:, i]``, written out (np.cross costs ~50 us a call)."""
  r, t = rot, target_rot
  return 0.5 * np.array(
    [
      np.dot(r[1], t[2]) - np.dot(r[2], t[1]),
      np.dot(r[2], t[0]) - np.dot(r[0], t[2]),
      np.dot(r[0], t[1]) - np.dot(r[1], t[0]),
    ]
  )


def impedance_torque(s: dict[str, np.ndarray], cmd: Command, law: LawConstants) -> np.ndarray:
  """``operational_space_torque`` in numpy: ``tau = J^T Lambda (K e - D xdot) + bias +
  nullspace posture``, with the runtime's per-axis K and D (mass-normalised).

  The same law as impjax/control/impedance.py, arranged for numpy's per-call cost (it runs 20
  times per control step): the translational and rotational task-space inertias are the
  diagonal blocks of ``J M^-1 J^T`` (one product, their two inverses in one call), and the
  nullspace term ``(I - M^-1 J^T Lambda J)^T p`` is ``p - J^T Lambda J M^-1 p``.
  """
  jacp, jacr, mass, qvel = s["jacp"], s["jacr"], s["mass"], s["qvel"]
  m_inv = np.linalg.inv(mass + _REG7)
  jac = np.concatenate([jacp, jacr])
  jm = jac @ m_inv
  a = jm @ jac.T
  lam = np.linalg.inv(a + _REG6)
  lam_pos, lam_rot = np.linalg.inv(np.stack([a[:3, :3], a[3:, 3:]]) + _REG3)
  k6, d6 = cmd.stiffness_6d, cmd.damping_6d
  vel = jac @ qvel
  force = k6[:3] * (cmd.setpoint_pos - s["pos"]) - d6[:3] * vel[:3]
  torque = k6[3:] * orientation_error(cmd.setpoint_rot, s["rot"]) - d6[3:] * vel[3:]
  wrench = np.concatenate([lam_pos @ force, lam_rot @ torque])
  kp = law.nullspace_kp
  posture = mass @ (kp * (law.home_qpos - s["q"]) - 2 * np.sqrt(kp) * qvel)
  tau = jac.T @ (wrench - lam @ (jm @ posture)) + s["bias"] + posture
  return np.clip(tau, -law.torque_limit, law.torque_limit)


class Scene:
  """One task scene in MuJoCo C with the env's reset randomisation and readouts."""

  def __init__(self, task: str, meta: dict[str, Any], seed: int = 0):
    import envs_mjx

    self.task, self.meta = task, meta
    self.cfg = envs_mjx.default_config(task)
    m = mujoco.MjModel.from_xml_path(os.path.join(ASSETS, f"{task}.xml"))
    m.opt.timestep = self.cfg.sim_dt
    m.opt.iterations, m.opt.ls_iterations = self.cfg.solver_iterations, self.cfg.ls_iterations
    fields = ("geom_pos", "geom_friction", "body_pos", "body_quat")
    # Without this the compiled table-top plane stays at 0.80 m whatever geom_pos says, so the
    # randomised table height reached the observation (table_z) but not the physics.
    backend_c.allow_frame_writes(m, fields)
    self.m, self.d = m, mujoco.MjData(m)
    self.m0 = {f: getattr(m, f).copy() for f in fields}
    self.rng = np.random.default_rng(seed)
    self.site = m.site("grip_site").id
    self.hand = m.body("hand").id
    self.arm_q = np.array([m.joint(j).qposadr[0] for j in panda.ARM_JOINTS])
    self.arm_v = np.array([m.joint(j).dofadr[0] for j in panda.ARM_JOINTS])
    names = [m.actuator(i).name for i in range(m.nu)]
    self.arm_act = np.array([names.index(f"tau{i}") for i in range(1, 8)])
    self.finger_act = np.array([i for i, n in enumerate(names) if n.startswith("finger")], int)
    self.finger_q = np.array([m.joint(f"finger_joint{i}").qposadr[0] for i in (1, 2)])
    self.tables = [m.geom("table_top").id, m.geom("table_body").id]
    self.law = LawConstants.from_meta(meta)
    # _sense's buffers and index, made once (it runs at every substep).
    self._jacp, self._jacr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
    self._full = np.zeros((m.nv, m.nv))
    self._arm_block = np.ix_(self.arm_v, self.arm_v)

  # ---- reset ----------------------------------------------------------------------------------
  def reset(self) -> None:
    m, d, cfg, rng = self.m, self.d, self.cfg, self.rng
    for f, v in self.m0.items():
      getattr(m, f)[:] = v
    self.table_z = NOMINAL_TABLE_Z + rng.uniform(*cfg.table_height)
    m.geom_pos[self.tables, 2] += self.table_z - NOMINAL_TABLE_Z
    m.geom_friction[self.tables[0], 0] = rng.uniform(*cfg.table_friction)
    mujoco.mj_resetData(m, d)
    d.qpos[self.arm_q] = panda.HOME_QPOS + rng.uniform(-cfg.init_qpos_noise, cfg.init_qpos_noise, 7)
    d.qpos[self.finger_q] = panda.FINGER_OPEN
    d.ctrl[self.finger_act] = panda.FINGER_OPEN
    self.grip = panda.FINGER_OPEN
    getattr(self, f"_reset_{self.task}")()
    mujoco.mj_forward(m, d)
    self.start = self._task_point()

  def _reset_lift(self) -> None:
    from envs_mjx.lift import CUBE_HALF

    a = self.m.joint("cube_joint").qposadr[0]
    xy, yaw = self.rng.uniform(-0.03, 0.03, 2), self.rng.uniform(-np.pi, np.pi)
    self.d.qpos[a : a + 3] = [xy[0], xy[1], self.table_z + CUBE_HALF]
    self.d.qpos[a + 3 : a + 7] = [np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)]

  def _reset_door(self) -> None:
    from envs_mjx import door

    b = self.m.body("door").id
    xy = np.asarray(door.DOOR_XY) + self.rng.uniform(-door.DOOR_XY_RANGE, door.DOOR_XY_RANGE, 2)
    self.door_yaw = self.rng.uniform(*door.DOOR_YAW_RANGE)
    self.door_pos = np.array([xy[0], xy[1], self.table_z])
    self.m.body_pos[b] = self.door_pos
    self.m.body_quat[b] = [np.cos(self.door_yaw / 2), 0, 0, np.sin(self.door_yaw / 2)]

  # ---- readouts -------------------------------------------------------------------------------
  def _task_point(self) -> np.ndarray:
    if self.task == "lift":
      return self.d.xpos[self.m.body("cube").id].copy()
    return self.d.site_xpos[self.m.site("handle_grip").id].copy()

  def _angles(self) -> tuple[float, float]:
    m, d = self.m, self.d
    return float(d.qpos[m.joint("door_hinge").qposadr[0]]), float(
      d.qpos[m.joint("handle_hinge").qposadr[0]]
    )

  def robot_state(self, energy: float) -> RobotState:
    d = self.d
    if self.task == "lift":
      cube = self.m.body("cube").id
      objects = {"cube_pos": d.xpos[cube].copy(), "cube_quat": d.xquat[cube].copy()}
    else:
      hinge, lever = self._angles()
      objects = {
        "handle_pos": self._task_point(),
        "hinge_angle": hinge,
        "lever_angle": lever,
        "door_pos": self.door_pos,
        "door_yaw": float(self.door_yaw),
      }
    return RobotState(
      ee_pos=d.site_xpos[self.site].copy(),
      ee_rot=d.site_xmat[self.site].reshape(3, 3).copy(),
      gripper_width=float(np.sum(d.qpos[self.finger_q])),
      energy=energy,
      objects=objects,
      table_z=self.table_z,
    )

  def success(self) -> bool:
    if self.task == "lift":
      from envs_mjx.lift import CUBE_HALF, LIFT_SUCCESS

      return bool(self._task_point()[2] - (self.table_z + CUBE_HALF) >= LIFT_SUCCESS)
    from envs_mjx import door

    hinge, _ = self._angles()
    moved = np.linalg.norm(self._task_point() - self.start)
    return bool(hinge >= door.DOOR_SUCCESS and moved >= door.HANDLE_SUCCESS)

  # ---- physics ------------------------------------------------------------------------------
  def _sense(self) -> dict[str, np.ndarray]:
    m, d = self.m, self.d
    jacp, jacr, full = self._jacp, self._jacr, self._full
    mujoco.mj_jac(m, d, jacp, jacr, d.site_xpos[self.site], self.hand)
    mujoco.mj_fullM(m, d, full)
    return {  # fancy indexing copies, so the buffers can be reused
      "jacp": jacp[:, self.arm_v],
      "jacr": jacr[:, self.arm_v],
      "mass": full[self._arm_block],
      "bias": d.qfrc_bias[self.arm_v].copy(),
      "q": d.qpos[self.arm_q].copy(),
      "qvel": d.qvel[self.arm_v].copy(),
      "pos": d.site_xpos[self.site].copy(),
      "rot": d.site_xmat[self.site].reshape(3, 3).copy(),
    }

  def control_period(self, cmd: Command) -> float:
    """The substeps of one control period under the impedance law; returns the energy (J)."""
    m, d = self.m, self.d
    if self.task == "door":  # the latch, switched at the period's start as the env does
      from envs_mjx import door

      hinge, lever = self._angles()
      d.eq_active[m.equality("latch").id] = lever < door.LATCH_RELEASE and hinge < door.LATCH_CATCH
    n_sub = int(round(self.cfg.control_dt / self.cfg.sim_dt))
    rate = self.cfg.gripper_speed * self.cfg.sim_dt
    energy = 0.0
    for _ in range(n_sub):
      self.grip = float(np.clip(self.grip - cmd.gripper * rate, 0.0, panda.FINGER_OPEN))
      mujoco.mj_step1(m, d)
      tau = impedance_torque(self._sense(), cmd, self.law)
      d.ctrl[self.arm_act] = tau
      d.ctrl[self.finger_act] = self.grip
      mujoco.mj_step2(m, d)
      energy += np_control.consumed_energy(tau, d.qvel[self.arm_v], self.cfg.sim_dt)
    return energy


def run_episode(rt: Runtime, scene: Scene) -> dict[str, Any]:
  scene.reset()
  rt.reset()
  energy, success, prims = 0.0, False, []
  for _ in range(rt.horizon):
    cmd = rt.step(scene.robot_state(energy))
    if cmd.new_primitive:
      prims.append(cmd.primitive)
    energy = scene.control_period(cmd)
    success = success or scene.success()
    if not np.all(np.isfinite(scene.d.qpos)):
      break
  return {"success": success, "primitives": prims}


def closed_loop(export_dir: str, episodes: int, seed: int = 0) -> dict[str, Any]:
  """Success rate of the exported policy over ``episodes`` MuJoCo C episodes."""
  rt = Runtime.load(export_dir)
  scene = Scene(rt.task, rt.meta, seed)
  results = [run_episode(rt, scene) for _ in range(episodes)]
  return {
    "success_rate": float(np.mean([r["success"] for r in results])),
    "episodes": episodes,
    "sample_primitives": [r["primitives"] for r in results[:3]],
  }

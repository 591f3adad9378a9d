"""The deployable chain: policy -> primitive state machine -> setpoint + adaptive stiffness.

``Runtime.step(state)`` runs one control step (10 Hz by default) in the order the training env
runs ``control_step`` (envs_mjx/base.py), shifted to the robot's clock: the feedback of the
previous step (adaptive stiffness from its tracking error and consumed energy, episode and
primitive bookkeeping) is applied when the state after it arrives, then the observation is
built, a new primitive is latched if the last one finished, and the running primitive gives
the setpoint for the next control period.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

import numpy as np

from impjax.runtime import control, format, observation
from impjax.runtime.policy import NumpyPolicy
from impjax.runtime.primitives import PRIMITIVE_NAMES, PrimitiveState, primitive_command
from impjax.runtime.primitives import start_primitive as _start


@dataclasses.dataclass
class RobotState:
  """What the runtime reads at each control step. Frames: the robot base/world frame of
  training (z up, metres, radians); the EE is the grip site between the fingertips.

  Attributes:
    ee_pos: (3,) EE position (m).
    ee_rot: (3, 3) EE rotation matrix (columns: the grip frame's axes in the world); or give
      ``ee_yaw`` instead (the gripper points down in every primitive).
    gripper_width: distance between the fingers (m; 0.08 fully open).
    energy: joint energy consumed over the last control period (J), ``sum_j |tau_j qd_j| dt``
      integrated at the robot's rate (``control.EnergyMeter``); or give ``joint_torque`` and
      ``joint_velocity`` (7,) for a one-sample estimate over the period.
    objects: the task's object state (``observation.TASK_INPUTS``), from perception.
    table_z: height of the table top (m; 0.80 nominal in training).
    ee_twist: (6,) EE velocity; not read (the damping acts in the robot's controller).
  """

  ee_pos: np.ndarray
  gripper_width: float
  objects: Mapping[str, Any]
  ee_rot: np.ndarray | None = None
  ee_yaw: float | None = None
  energy: float | None = None
  joint_torque: np.ndarray | None = None
  joint_velocity: np.ndarray | None = None
  table_z: float = 0.8
  ee_twist: np.ndarray | None = None

  def yaw(self) -> float:
    if self.ee_yaw is not None:
      return float(self.ee_yaw)
    if self.ee_rot is None:
      raise ValueError("RobotState needs ee_rot or ee_yaw")
    return control.yaw_of(self.ee_rot)


@dataclasses.dataclass
class Command:
  """The impedance controller's input for the next control period.

  Stiffness is mass-normalised (1/s^2, as robosuite's ``kp``): the env's controller applies
  ``Lambda (K e - D xdot)`` with ``Lambda`` the task-space inertia (docs/deploy.md).
  """

  setpoint_pos: np.ndarray  # (3,) m
  setpoint_yaw: float  # rad; orientation = yaw_rotation(setpoint_yaw) (gripper down)
  setpoint_rot: np.ndarray  # (3, 3)
  stiffness: np.ndarray  # (4,) Kx, Ky, Kz, Kpsi (1/s^2)
  stiffness_6d: np.ndarray  # (6,) x, y, z, roll, pitch, yaw (roll/pitch fixed)
  damping_6d: np.ndarray  # (6,) D = 2 zeta sqrt(K) (1/s)
  gripper: float  # -1 open, +1 close, 0 hold
  finger_target: float  # per-finger position target after this period's ramp (m)
  primitive: str  # the running primitive's name
  primitive_index: int  # its index among the task's skills (the policy's choice)
  params: np.ndarray  # its parameters in [-1, 1]
  new_primitive: bool  # latched at this step (the policy ran)
  primitive_done: bool  # it ends with this period; the next step asks the policy again
  episode_over: bool  # this period is the episode's last (the training horizon)
  step: int  # control steps since reset, this one included
  observation: np.ndarray  # what the policy saw (the latest one)


class Runtime:
  """One robot's policy runtime, loaded from an ``impjax export`` folder."""

  def __init__(self, meta: dict[str, Any], weights: dict[str, np.ndarray]):
    self.meta = meta
    self.task = meta["task"]
    if self.task not in observation.TASK_OBS:
      raise format.ExportFormatError(
        f"the runtime builds observations for {sorted(observation.TASK_OBS)}, not {self.task!r}"
      )
    self.ctrl = meta["controller"]
    self.prim_cfg = meta["primitives"]
    self.method = meta["method_flags"]
    self.skills = tuple(meta["skills"])
    self.skill_ids = tuple(PRIMITIVE_NAMES.index(s) for s in self.skills)
    self.control_dt = float(meta["timing"]["control_dt"])
    self.horizon = int(meta["timing"]["horizon"])
    self.policy = NumpyPolicy(weights, len(self.skills), int(meta["param_size"]))
    if self.policy.observation_size != observation.observation_size(self.task):
      raise format.ExportFormatError(
        f"policy takes {self.policy.observation_size} inputs; a {self.task} observation has "
        f"{observation.observation_size(self.task)}"
      )
    self.reset()

  @classmethod
  def load(cls, folder: str) -> Runtime:
    return cls(format.read_meta(folder), format.read_weights(folder))

  def reset(self) -> None:
    """A new episode: the first ``step`` asks the policy (env ``reset``'s info)."""
    self.stiffness = np.full(4, float(self.ctrl["fixed_stiffness"]))
    self.gripper_closed = 0.0
    self.finger_target = float(self.meta["robot"]["finger_open"])
    self.prim: PrimitiveState | None = None
    self.setpoint = np.zeros(3)
    self.setpoint_yaw = 0.0
    self.steps = 0
    self._needs_action = True
    self._local = 0

  # ---- the pieces of one step ------------------------------------------------------------------
  def initial_stiffness(self, prim_id: int, params: np.ndarray) -> np.ndarray:
    """The stiffness a primitive starts with: its last four parameters, or the fixed gain."""
    c = self.ctrl
    if not self.method["stiffness_action"]:
      return np.full(4, float(c["fixed_stiffness"]))
    offset = self.meta["position_param_dim"][prim_id]
    k_raw = np.concatenate([params, np.zeros(4)])[offset : offset + 4]
    return c["k_min"] + (c["k_max"] - c["k_min"]) * (k_raw + 1.0) / 2.0

  def observation(self, state: RobotState) -> np.ndarray:
    observation.check_objects(self.task, state.objects)
    pos = np.asarray(state.ee_pos, np.float64)
    robot = observation.robot_obs(
      pos,
      state.yaw(),
      float(state.gripper_width),
      self.gripper_closed,
      self.stiffness,
      float(state.table_z),
      self.meta,
    )
    task = observation.TASK_OBS[self.task](pos, state.objects, float(state.table_z), self.meta)
    return np.concatenate([robot, task]).astype(np.float32)

  def _energy(self, state: RobotState) -> float:
    if state.energy is not None:
      return float(state.energy)
    if state.joint_torque is not None and state.joint_velocity is not None:
      return control.consumed_energy(state.joint_torque, state.joint_velocity, self.control_dt)
    raise ValueError(
      "the adaptive law needs RobotState.energy (or joint_torque and joint_velocity)"
    )

  def _feedback(self, state: RobotState, pos: np.ndarray, yaw: float) -> None:
    """End of the previous control step: adaptive stiffness, then the primitive bookkeeping."""
    if self.ctrl["adaptive"] and self.method["adaptive"]:
      error = np.concatenate([self.setpoint - pos, [control.wrap_angle(self.setpoint_yaw - yaw)]])
      self.stiffness = control.adaptive_stiffness_step(
        self.stiffness,
        error,
        self._energy(state),
        beta=float(self.ctrl["beta"]),
        gamma=float(self.ctrl["gamma"]),
        dt=self.control_dt,
        k_min=float(self.ctrl["k_min"]),
        k_max=float(self.ctrl["k_max"]),
      )

  def _latch(self, obs: np.ndarray, pos: np.ndarray, yaw: float, origin: np.ndarray) -> None:
    local, params, _ = self.policy.act(obs)
    prim_id = self.skill_ids[local]
    params = np.clip(params, -1.0, 1.0)
    self._local = local
    self.prim = _start(prim_id, params, pos - origin, yaw)
    self.stiffness = self.initial_stiffness(prim_id, params)
    self.setpoint, self.setpoint_yaw = pos.copy(), yaw

  def primitive_origin(self, state: RobotState) -> np.ndarray:
    """The primitives' frame origin in the world (envs_mjx's ``primitive_origin``): raised by
    the table's height above 0.80 m in the "table" frame (exports before it: "world")."""
    if self.meta.get("primitive_frame", "world") == "table":
      nominal = float(self.meta["nominal_table_z"])
      return np.array([0.0, 0.0, float(state.table_z) - nominal])
    return np.zeros(3)

  def _setpoint(self, pos: np.ndarray, yaw: float, origin: np.ndarray):
    """Primitive logic (in the primitives' frame, ``pos`` there) -> waypoint (clipped to the
    workspace) -> interpolated world setpoint."""
    c = self.ctrl
    cmd, self.prim = primitive_command(self.prim, pos, yaw, self.prim_cfg)
    lim = self.prim_cfg["position_limits"]
    waypoint = np.clip(cmd.waypoint, np.asarray(lim[0]), np.asarray(lim[1])) + origin
    if c["interpolate"] and self.method["interpolate"]:
      self.setpoint = control.interpolate_setpoint(self.setpoint, waypoint, c["max_pos_step"])
      dyaw = float(control.wrap_angle(cmd.yaw - self.setpoint_yaw))
      self.setpoint_yaw = self.setpoint_yaw + float(
        np.clip(dyaw, -c["max_yaw_step"], c["max_yaw_step"])
      )
    else:
      self.setpoint, self.setpoint_yaw = waypoint, float(cmd.yaw)
    if cmd.gripper != 0:
      self.gripper_closed = 1.0 if cmd.gripper > 0 else 0.0
    return cmd

  def step(self, state: RobotState) -> Command:
    """One control step: returns the command to hold for the next ``control_dt`` seconds."""
    pos = np.asarray(state.ee_pos, np.float64)
    yaw = state.yaw()
    if self.steps > 0:
      self._feedback(state, pos, yaw)
    obs = self.observation(state)
    new = self._needs_action
    # The primitives run in their training frame (see primitive_origin).
    origin = self.primitive_origin(state)
    if new:
      self._latch(obs, pos, yaw, origin)
    cmd = self._setpoint(pos - origin, yaw, origin)
    robot = self.meta["robot"]
    ramp = robot["gripper_speed"] * self.control_dt
    self.finger_target = float(
      np.clip(self.finger_target - cmd.gripper * ramp, 0.0, robot["finger_open"])
    )
    self.steps += 1
    over = self.steps >= self.horizon
    self._needs_action = bool(cmd.done or over)
    return self._command(cmd, obs, new, over)

  def _command(self, cmd, obs: np.ndarray, new: bool, over: bool) -> Command:
    k_rp = float(self.ctrl["k_roll_pitch"])
    k6 = np.array([*self.stiffness[:3], k_rp, k_rp, self.stiffness[3]])
    return Command(
      setpoint_pos=self.setpoint.copy(),
      setpoint_yaw=float(self.setpoint_yaw),
      setpoint_rot=control.yaw_rotation(self.setpoint_yaw),
      stiffness=self.stiffness.copy(),
      stiffness_6d=k6,
      damping_6d=control.critical_damping(k6, float(self.ctrl["damping_ratio"])),
      gripper=float(cmd.gripper),
      finger_target=self.finger_target,
      primitive=self.skills[self._local],
      primitive_index=self._local,
      params=self.prim.params.copy(),
      new_primitive=new,
      primitive_done=bool(cmd.done),
      episode_over=over,
      step=self.steps,
      observation=obs,
    )

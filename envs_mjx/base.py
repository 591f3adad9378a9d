"""Panda primitive environment: the shared machinery of every task.

One ``step`` is one primitive call (MAPLE's layout); ``control_step`` is one low-level control
step, for trainers that keep every env busy (an env whose primitive finished takes its next
action at once) and for benchmarks. Every physics substep runs the impedance controller on fresh
kinematics; every control step runs the primitive logic and the adaptive stiffness law.
"""

from __future__ import annotations

import dataclasses
import os
from typing import Any

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx

from envs_mjx import physics
from envs_mjx.panda import ARM_JOINTS, FINGER_OPEN, HOME_QPOS, TORQUE_LIMIT  # noqa: F401 (re-exported)
from envs_mjx.types import State
from impjax import affordance
from impjax import validation as v
from impjax.control import (
  ControllerConfig,
  adaptive_stiffness_step,
  consumed_energy,
  interpolate_setpoint,
  operational_space_torque,
  wrap_angle,
  yaw_of,
  yaw_rotation,
)
from impjax.methods import MethodConfig, get_method
from impjax.primitives import (
  NUM_STIFFNESS,
  POSITION_PARAM_DIM,
  PRIMITIVE_NAMES,
  PrimitiveConfig,
  primitive_command,
  reach_point,
  start_primitive,
)

ASSET_DIR = os.path.dirname(__file__)
BACKENDS = ("mjx", "c")
PRIMITIVE_FRAMES = ("table", "world")
NOMINAL_TABLE_Z = 0.8  # table top (m) before the randomised height offset
MAX_SUBSTEPS = 1000


# The stiffness coupling's settings (TaskConfig fields): a method that scores MAPLE's affordance
# (no coupling) is not compared on them.
COUPLING_KEYS = (
  "coupling_weight",
  "couple_unscored",
  "coupling_unscored_bonus",
  "coupling_tax",
  "coupling_tax_weight",
  "coupling_box_scale",
  "coupling_box_decay",
)


@dataclasses.dataclass(frozen=True)
class TaskConfig:
  """Everything a task run depends on; defaults in one place, tasks override."""

  method: str = "imp-hrl"
  sim_dt: float = 0.005  # MAPLE: 0.002; 0.005 is stable here and 2.5x cheaper
  control_dt: float = 0.1  # 10 Hz control as MAPLE
  horizon: int = 150  # low-level control steps per episode
  solver_iterations: int = 4
  ls_iterations: int = 6
  reward_scale: float = 5.0
  aff_penalty: float = 15.0  # MAPLE's aff_penalty_fac
  aff_scale: float = 10.0  # lambda
  stiffness_aff_scale: float = 1.0  # lambda_K
  coupling_weight: float = affordance.COUPLING_WEIGHT  # w: compliance bonus a_pos (1 + w a_K)
  # The stiffness term on primitives no keypoint scores (atomic, gripper, Door's reach), as
  # 1 - w (1 - a_K): without it those calls score 1 at any stiffness, and they make the
  # episodes' max forces on Lift and Door (docs/data/cpu-2026-12-18/forces/).
  couple_unscored: bool = True
  # Unscored primitives scored as placed ones, 1 + w a_K (MAPLE scores them 1, as a placed
  # call), in place of couple_unscored's 1 - w (1 - a_K) (which it overrides): the coupling
  # then pays no primitive ~4.5 a call more than another for being scored (Wipe: IMP-HRL makes
  # no atomic calls, MAPLE's are 80 % atomic). Measured, it does not help: a Wipe run with it
  # turned to atomic calls hovering compliant above the table, which take the whole bonus at no
  # cost to the task (docs/results.md "Session 22"). Off.
  coupling_unscored_bonus: bool = False
  # Placed primitives pay the stiffness term as a tax, a_pos (1 - w (1 - a_K)), in place of the
  # bonus a_pos (1 + w a_K): with the unscored term (couple_unscored) every primitive then pays
  # a price for stiffness and none scores more for being scored. The bonus (coupling_tax off,
  # the default until session 33) pays a placed call 15 w (4.5) more than an unscored one at
  # any stiffness: IMP-HRL's Wipe policies made no atomic call and learnt ~3x later than the
  # coupling-free case1 (docs/results.md "Session 22"), and at 1,024 envs on one H100 Wipe seed
  # 0 ended at 49 % with the bonus, 92 % with the tax (session 33; Cleanup 82 / 95 %, Lift and
  # Door as the bonus's, Door's force 148 N pooled against 67, MAPLE 225: docs/design.md).
  # The bonus box (coupling_box_scale, coupling_box_decay) has nothing to shape then: an error.
  coupling_tax: bool = True
  # The tax's weight on placed calls (None: coupling_weight, which the unscored term keeps; the
  # tax's records from before this was recorded): at 0.1 a placed call at K_max pays
  # 15 * 0.1 * tanh(1) = 1.1 over MAPLE's penalty, 7.6 % of its 15 points (SPEC (b)'s "small
  # fraction"; at 0.3: 3.4, 23 %). Unused with coupling_tax off (the bonus uses coupling_weight).
  coupling_tax_weight: float | None = 0.1
  # The compliance bonus's keypoint box as a fraction of the position term's (tau): 1 pays it
  # in MAPLE's whole box; below 1 only nearer the keypoint (Lift: compliant grasps hold the
  # cube less far off its centre than MAPLE's 3 cm box allows, docs/results.md "Session 19").
  coupling_box_scale: float = 1.0
  # lambda of that box's tanh fall-off (None: aff_scale, MAPLE's 10 per metre of L1 excess, at
  # which 1 cm past the box still pays 90 %; 100 pays 24 % there).
  coupling_box_decay: float | None = None
  # Wipe only: the reach/push keypoint box (MAPLE's tau) narrowed in xy to the stain left (its
  # radius plus the pad's footprint), so pushes far from the last markers score low; off: MAPLE's
  # box at every stage. The policy's late pushes start 8-12 cm from the markers left, but a
  # fork of the Wipe run with it on learnt less (68 % against 82 %, docs/results.md "Session 21").
  stain_tau: bool = False
  # Wipe only: the observation also holds the vector from the pad to the nearest marker left
  # (SPEC's, MAPLE's condensed one, has their centroid and radius only, which lies off the
  # stain in most of the learnt policy's failures: scattered leftovers, docs/results.md
  # "Session 21"). Off: SPEC's observation.
  stain_nearest_obs: bool = False
  skills: tuple[str, ...] = ("atomic", "reach", "grasp", "push", "open")
  gripper_speed: float = 0.1  # m/s per finger: a full sweep in 0.4 s (4 control steps)
  # Domain randomisation, drawn afresh on every reset.
  table_friction: tuple[float, float] = (0.5, 1.2)
  table_height: tuple[float, float] = (-0.02, 0.02)  # offset from NOMINAL_TABLE_Z
  # Frame of the primitives' positions (bounds, lift height, limits): "table" moves it with the
  # randomised table height (MAPLE's bounds are for a fixed 0.80 m table), "world" keeps it fixed.
  primitive_frame: str = "table"
  init_qpos_noise: float = 0.05  # rad, uniform per arm joint: moves the initial EE position
  max_qvel: float = 100.0  # beyond this the physics is declared unstable
  # Physics of control_step: "mjx" (MJX, any device) or "c" (MuJoCo C through jitted host
  # callbacks, envs_mjx.backend_c: faster on CPU from ~64 envs; no autodiff).
  backend: str = "mjx"
  c_nthread: int = 1  # host threads of the "c" backend's callbacks
  controller: ControllerConfig = ControllerConfig()
  primitives: PrimitiveConfig = PrimitiveConfig()

  def __post_init__(self):
    # Names first: their messages list the valid ones.
    v.STRING.check("method", self.method)
    get_method(self.method)
    if self.backend not in BACKENDS:
      raise ValueError(f"unknown backend {self.backend!r}; valid backends: {', '.join(BACKENDS)}")
    v.check_fields(self, TASK_CHECKS)
    for s in self.skills:
      if s not in PRIMITIVE_NAMES:
        raise ValueError(f"unknown skill {s!r}; valid skills: {', '.join(PRIMITIVE_NAMES)}")
    n_sub = self.control_dt / self.sim_dt
    if abs(n_sub - round(n_sub)) > 1e-6 or n_sub < 1:
      raise ValueError(
        f"control_dt ({self.control_dt}) must be a whole multiple of sim_dt ({self.sim_dt})"
      )
    if n_sub > MAX_SUBSTEPS:  # a typo'd sim_dt would otherwise compile a scan this long
      raise ValueError(
        f"control_dt / sim_dt = {n_sub:.0f} physics substeps per control step; at most "
        f"{MAX_SUBSTEPS}: raise sim_dt"
      )
    if self.coupling_tax and (
      self.coupling_box_scale != 1.0 or self.coupling_box_decay is not None
    ):
      raise ValueError(
        "coupling_box_scale / coupling_box_decay shape the compliance bonus, which coupling_tax "
        "replaces (on by default): drop them or turn coupling_tax off (--env coupling_tax=false)"
      )
    if self.coupling_tax and self.coupling_unscored_bonus:
      # The tax already prices an unscored call as a placed one at a_pos = 1; the bonus would pay
      # it the default's compliance bonus that the tax takes from placed calls.
      raise ValueError(
        "coupling_unscored_bonus scores unscored calls with the compliance bonus, which "
        "coupling_tax removes (on by default): turn one of them off (--env coupling_tax=false)"
      )
    # Explicit integration of the impedance law is stable for sqrt(K_max) * sim_dt well below 1.
    k_max = self.controller.k_max
    if np.sqrt(k_max) * self.sim_dt > 0.5:
      raise ValueError(
        f"k_max={k_max} with sim_dt={self.sim_dt} is unstable "
        f"(sqrt(k_max)*sim_dt = {np.sqrt(k_max) * self.sim_dt:.2f} > 0.5): "
        "lower k_max or sim_dt"
      )


# What each TaskConfig field allows (tests assert every field has an entry: add one with a new
# field). Controller and primitive fields are checked by their own configs.
TASK_CHECKS: dict[str, v.Kind] = {
  "method": v.STRING,
  "sim_dt": v.POSITIVE,
  "control_dt": v.POSITIVE,
  "horizon": v.POSITIVE_INT,
  "solver_iterations": v.POSITIVE_INT,
  "ls_iterations": v.POSITIVE_INT,
  "reward_scale": v.POSITIVE,
  "aff_penalty": v.NON_NEGATIVE,
  "aff_scale": v.NON_NEGATIVE,
  "stiffness_aff_scale": v.NON_NEGATIVE,
  "coupling_weight": v.PROBABILITY,
  "couple_unscored": v.BOOL,
  "coupling_unscored_bonus": v.BOOL,
  "coupling_tax": v.BOOL,
  "coupling_tax_weight": v.optional(v.PROBABILITY),
  "coupling_box_scale": v.UNIT_OPEN_CLOSED,
  "coupling_box_decay": v.optional(v.NON_NEGATIVE),
  "stain_tau": v.BOOL,
  "stain_nearest_obs": v.BOOL,
  "skills": v.sequence_of(v.STRING, non_empty=True),
  "gripper_speed": v.POSITIVE,
  "table_friction": v.ordered_pair(v.NON_NEGATIVE),
  "table_height": v.ordered_pair(v.FINITE),
  "primitive_frame": v.one_of(*PRIMITIVE_FRAMES),
  "init_qpos_noise": v.NON_NEGATIVE,
  "max_qvel": v.POSITIVE,
  "backend": v.one_of(*BACKENDS),
  "c_nthread": v.POSITIVE_INT,
  "controller": v.instance(ControllerConfig),
  "primitives": v.instance(PrimitiveConfig),
}


def apply_overrides(config: TaskConfig, overrides: dict[str, Any]) -> TaskConfig:
  """``make(name, beta=2.0, horizon=100, ...)``: top-level, controller or primitive fields."""
  overrides = {key: v.frozen(value) for key, value in overrides.items()}
  top, ctrl, prim = {}, {}, {}
  top_names = {f.name for f in dataclasses.fields(TaskConfig)}
  ctrl_names = {f.name for f in dataclasses.fields(ControllerConfig)}
  prim_names = {f.name for f in dataclasses.fields(PrimitiveConfig)}
  for key, value in overrides.items():
    if key in top_names:
      top[key] = value
    elif key in ctrl_names:
      ctrl[key] = value
    elif key in prim_names:
      prim[key] = value
    else:
      valid = sorted(top_names | ctrl_names | prim_names)
      raise ValueError(f"unknown env option {key!r}; valid options: {', '.join(valid)}")
  config = dataclasses.replace(config, **top)
  if ctrl:
    config = dataclasses.replace(config, controller=dataclasses.replace(config.controller, **ctrl))
  if prim:
    config = dataclasses.replace(config, primitives=dataclasses.replace(config.primitives, **prim))
  return config


class PandaPrimitiveEnv:
  """Base class. Subclasses set ``xml_name`` and implement the task hooks."""

  xml_name: str = ""
  # Geoms whose contact with the robot counts as interaction force (task sets them).
  force_geom_names: tuple[str, ...] = ("table_top",)
  robot_geom_names: tuple[str, ...] = ("hand_capsule", "left_pad", "right_pad")
  # Per-env settings in ``info`` (the adaptive gains, reset from the config): trainers may set
  # them after reset (e.g. a beta/gamma sweep) and their auto-resets keep them.
  persistent_info_keys: tuple[str, ...] = ("beta", "gamma")
  # Whether the reward reads info["prim_sampled_force"] (the force sampled once per control
  # step): only Wipe's does, so the other tasks skip that contact-force pass.
  reward_uses_sampled_force: bool = False
  # mjx.Model fields that ``randomized_model`` changes per env: the "c" backend writes them
  # into its C model before each env's step (tasks that randomise more fields extend this).
  randomized_model_fields: tuple[str, ...] = ("geom_pos", "geom_friction")

  def __init__(self, config: TaskConfig):
    self.config = config
    # TaskConfig checked its fields when built (TaskConfig.__post_init__).
    self.method: MethodConfig = get_method(config.method)
    self.n_substeps = int(round(config.control_dt / config.sim_dt))

    mj_model = mujoco.MjModel.from_xml_path(os.path.join(ASSET_DIR, self.xml_name))
    mj_model.opt.timestep = config.sim_dt
    mj_model.opt.iterations = config.solver_iterations
    mj_model.opt.ls_iterations = config.ls_iterations
    self._mj_model = mj_model
    self._mjx_model = mjx.put_model(mj_model)

    self._site = mj_model.site("grip_site").id
    self._hand_body = mj_model.body("hand").id
    self._arm_qpos = np.array([mj_model.joint(j).qposadr[0] for j in ARM_JOINTS])
    self._arm_dof = np.array([mj_model.joint(j).dofadr[0] for j in ARM_JOINTS])
    names = [mj_model.actuator(i).name for i in range(mj_model.nu)]
    self._arm_act = np.array([names.index(f"tau{i}") for i in range(1, 8)])
    self._finger_act = np.array([i for i, n in enumerate(names) if n.startswith("finger")], int)
    self._finger_qpos = np.array(
      [
        mj_model.joint(f"finger_joint{i}").qposadr[0]
        for i in (1, 2)
        if self._has_joint(f"finger_joint{i}")
      ],
      int,
    )
    self._robot_geoms = np.array(
      [mj_model.geom(g).id for g in self.robot_geom_names if self._has_geom(g)], int
    )
    self._force_geoms = np.array([mj_model.geom(g).id for g in self.force_geom_names], int)
    self._table_geoms = np.array([mj_model.geom("table_top").id, mj_model.geom("table_body").id])
    self._table_top = mj_model.geom("table_top").id

    self._skill_ids = np.array([PRIMITIVE_NAMES.index(s) for s in config.skills], np.int32)
    self.num_primitives = len(config.skills)
    extra = NUM_STIFFNESS if self.method.stiffness_action else 0
    self.max_param_dim = max(POSITION_PARAM_DIM[i] for i in self._skill_ids) + extra
    self.action_size = self.num_primitives + self.max_param_dim
    self.primitive_names = tuple(config.skills)
    self._max_calls = int(max(config.primitives.max_calls[i] for i in self._skill_ids))
    self._post_init()
    self._c_physics = None
    if config.backend == "c":
      from envs_mjx.backend_c import CPhysics

      self._c_physics = CPhysics(
        self, nthread=config.c_nthread, model_fields=self.randomized_model_fields
      )
    self.observation_size = int(jax.eval_shape(self.reset, jax.random.PRNGKey(0)).obs.shape[-1])

  # ---- task hooks -----------------------------------------------------------------------------
  def _post_init(self) -> None:
    pass

  def _reset_task(
    self, rng: jax.Array, qpos: jax.Array, table_z: jax.Array
  ) -> tuple[jax.Array, dict]:
    """Places objects; returns qpos and task info."""
    raise NotImplementedError

  def _task_obs(self, data: mjx.Data, info: dict) -> jax.Array:
    raise NotImplementedError

  def _task_reward(self, data: mjx.Data, info: dict) -> tuple[jax.Array, jax.Array, dict]:
    """Returns (reward in [0, 1] before scaling, success 0/1, updated task info)."""
    raise NotImplementedError

  def task_stages(self, state: State) -> dict[str, jax.Array]:
    """Bools of the task's intermediate stages at ``state`` (its success excluded), in the order
    a solution passes them; ``impjax eval`` reports the fraction of episodes reaching each."""
    return {}

  def keypoints(self, data: mjx.Data, info: dict) -> tuple[jax.Array, jax.Array, jax.Array]:
    """Affordance keypoints for every global primitive id.

    Returns (points (7, N, 3), mask (7, N) bool, tau (7, 3)). A primitive with an all-False mask
    gets affordance 0 (MAPLE's empty list); set ``self._aff_exempt`` for those scored 1.
    """
    raise NotImplementedError

  # ---- properties -----------------------------------------------------------------------------
  @property
  def mj_model(self) -> mujoco.MjModel:
    return self._mj_model

  @property
  def mjx_model(self) -> mjx.Model:
    return self._mjx_model

  @property
  def episode_control_steps(self) -> int:
    """Control steps that cover one whole episode: the horizon plus the longest primitive's
    calls (a primitive started at the last step runs on past it). Evaluators use it."""
    return self.config.horizon + max(self.config.primitives.max_calls)

  @property
  def dt(self) -> float:
    return self.config.control_dt

  def _has_joint(self, name: str) -> bool:
    return mujoco.mj_name2id(self._mj_model, mujoco.mjtObj.mjOBJ_JOINT, name) >= 0

  def _has_geom(self, name: str) -> bool:
    return mujoco.mj_name2id(self._mj_model, mujoco.mjtObj.mjOBJ_GEOM, name) >= 0

  # ---- model randomisation --------------------------------------------------------------------
  def randomized_model(self, info: dict) -> mjx.Model:
    """The per-env model: table height and friction from ``info`` (vmaps over envs)."""
    m = self._mjx_model
    geom_pos = m.geom_pos.at[self._table_geoms, 2].add(info["table_dz"])
    geom_friction = m.geom_friction.at[self._table_top, 0].set(info["table_friction"])
    return m.replace(geom_pos=geom_pos, geom_friction=geom_friction)

  # ---- kinematics helpers ---------------------------------------------------------------------
  def primitive_origin(self, info: dict) -> jax.Array:
    """Origin of the primitives' frame in the world: raised by the table's randomised height
    offset in the "table" frame, so a parameter means the same place above the table."""
    dz = info["table_dz"] if self.config.primitive_frame == "table" else jnp.zeros(())
    return jnp.array([0.0, 0.0, 1.0]) * dz

  def ee_pose(self, data: mjx.Data) -> tuple[jax.Array, jax.Array]:
    return data.site_xpos[self._site], data.site_xmat[self._site].reshape(3, 3)

  def gripper_opening(self, data: mjx.Data) -> jax.Array:
    if self._finger_qpos.size == 0:
      return jnp.zeros(())
    return jnp.sum(data.qpos[self._finger_qpos]) / (2 * FINGER_OPEN)

  def arm_torque(self, m: mjx.Model, d: mjx.Data, info: dict) -> jax.Array:
    """Impedance-control torques for the arm joints on (fresh) data ``d``."""
    ctrl = self.config.controller
    pos, rot = self.ee_pose(d)
    jacp, jacr = mjx.jac(m, d, pos, self._hand_body)
    jacp, jacr = jacp[self._arm_dof].T, jacr[self._arm_dof].T
    mass = mjx.full_m(m, d)[self._arm_dof][:, self._arm_dof]
    k = info["stiffness"]
    return operational_space_torque(
      jacp=jacp,
      jacr=jacr,
      mass_matrix=mass,
      bias=d.qfrc_bias[self._arm_dof],
      q=d.qpos[self._arm_qpos],
      qvel=d.qvel[self._arm_dof],
      pos=pos,
      rot=rot,
      target_pos=info["setpoint"],
      target_rot=yaw_rotation(info["setpoint_yaw"]),
      stiffness_pos=k[:3],
      stiffness_rot=jnp.array([ctrl.k_roll_pitch, ctrl.k_roll_pitch, k[3]]),
      damping_ratio=ctrl.damping_ratio,
      posture=jnp.asarray(HOME_QPOS),
      nullspace_kp=ctrl.nullspace_kp,
      torque_limit=jnp.asarray(TORQUE_LIMIT),
      inverse=ctrl.inverse,
    )

  def interaction_force(self, d: mjx.Data) -> jax.Array:
    """Summed normal force between the robot and the task's force geoms (N)."""
    fn = physics.contact_normal_forces(d)
    mask = physics.pair_mask(d, self._robot_geoms, self._force_geoms)
    return jnp.sum(jnp.where(mask, fn, 0.0))

  # ---- reset ----------------------------------------------------------------------------------
  def reset(self, rng: jax.Array) -> State:
    cfg = self.config
    rng, k_fric, k_h, k_q, k_task = jax.random.split(rng, 5)
    table_friction = jax.random.uniform(
      k_fric, (), minval=cfg.table_friction[0], maxval=cfg.table_friction[1]
    )
    table_dz = jax.random.uniform(k_h, (), minval=cfg.table_height[0], maxval=cfg.table_height[1])
    table_z = NOMINAL_TABLE_Z + table_dz
    qpos = jnp.asarray(self._mj_model.qpos0, jnp.float32)
    noise = jax.random.uniform(k_q, (7,), minval=-cfg.init_qpos_noise, maxval=cfg.init_qpos_noise)
    qpos = qpos.at[self._arm_qpos].set(jnp.asarray(HOME_QPOS, jnp.float32) + noise)
    qpos = qpos.at[self._finger_qpos].set(FINGER_OPEN)
    qpos, task_info = self._reset_task(k_task, qpos, table_z)

    # Task info goes in before the model is built, so tasks can randomise the model from it.
    info: dict[str, Any] = {"table_dz": table_dz, "table_friction": table_friction, **task_info}
    m = self.randomized_model(info)
    data = mjx.make_data(m)
    ctrl = jnp.zeros(self._mj_model.nu).at[self._finger_act].set(FINGER_OPEN)
    data = data.replace(qpos=qpos, ctrl=ctrl)
    data = mjx.forward(m, data)
    pos, rot = self.ee_pose(data)
    yaw = yaw_of(rot)
    n_p = self.max_param_dim
    info.update(
      rng=rng,
      table_z=table_z,
      prim=start_primitive(jnp.int32(self._skill_ids[0]), jnp.zeros(n_p), pos, yaw),
      stiffness=jnp.full((NUM_STIFFNESS,), cfg.controller.fixed_stiffness, jnp.float32),
      setpoint=pos,
      setpoint_yaw=yaw,
      gripper_ctrl=jnp.asarray(FINGER_OPEN, jnp.float32),
      gripper_closed=jnp.zeros(()),
      needs_action=jnp.array(True),
      primitive_done=jnp.array(False),
      transition_valid=jnp.array(False),
      steps=jnp.zeros((), jnp.int32),
      affordance=jnp.ones(()),
      energy=jnp.zeros(()),
      prim_max_force=jnp.zeros(()),
      prim_sampled_force=jnp.zeros(()),
      last_reward=jnp.zeros(()),
      beta=jnp.asarray(cfg.controller.beta, jnp.float32),
      gamma=jnp.asarray(cfg.controller.gamma, jnp.float32),
    )
    metrics = {
      "success": jnp.zeros(()),
      "max_contact_force": jnp.zeros(()),
      "unstable": jnp.zeros(()),
      "clipped_params": jnp.zeros(()),
      "num_primitives": jnp.zeros(()),
    }
    if self._c_physics is not None:
      info["c_state"] = self._c_physics.init_state(data.qpos, data.qvel, data.ctrl)
    obs = self._obs(data, info)
    return State(
      data=data, obs=obs, reward=jnp.zeros(()), done=jnp.zeros(()), metrics=metrics, info=info
    )

  # ---- observation ----------------------------------------------------------------------------
  def _obs(self, data: mjx.Data, info: dict) -> jax.Array:
    ctrl = self.config.controller
    pos, rot = self.ee_pose(data)
    yaw = yaw_of(rot)
    k_hat = (info["stiffness"] - ctrl.k_min) / (ctrl.k_max - ctrl.k_min)
    robot = jnp.concatenate(
      [
        pos,
        jnp.array([jnp.cos(2 * yaw), jnp.sin(2 * yaw)]),  # the gripper is symmetric under pi
        jnp.atleast_1d(self.gripper_opening(data)),
        jnp.atleast_1d(info["gripper_closed"]),
        k_hat,
        jnp.atleast_1d(info["table_z"]),
        # No time input: training bootstraps through episode ends (MAPLE), so a time feature
        # would ask the critic for values at times it never sees as decision states.
      ]
    )
    return jnp.concatenate([robot, self._task_obs(data, info)]).astype(jnp.float32)

  # ---- action decoding and affordance ---------------------------------------------------------
  def decode_action(self, action: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
    """(global primitive id, params clipped to [-1, 1], number of clipped entries)."""
    if action.shape[-1] != self.action_size:
      raise ValueError(
        f"action has shape {action.shape}; expected (..., {self.action_size}) = "
        f"{self.num_primitives} primitive scores + {self.max_param_dim} parameters"
      )
    local = jnp.argmax(action[: self.num_primitives])
    raw = action[self.num_primitives :]
    clipped = jnp.sum(jnp.abs(raw) > 1.0).astype(jnp.float32)
    return jnp.asarray(self._skill_ids)[local], jnp.clip(raw, -1.0, 1.0), clipped

  def initial_stiffness(self, prim_id: jax.Array, params: jax.Array) -> jax.Array:
    ctrl = self.config.controller
    if not self.method.stiffness_action:
      return jnp.full((NUM_STIFFNESS,), ctrl.fixed_stiffness, jnp.float32)
    offset = jnp.asarray(POSITION_PARAM_DIM)[prim_id]
    padded = jnp.concatenate([params, jnp.zeros(NUM_STIFFNESS)])
    k_raw = jax.lax.dynamic_slice(padded, (offset,), (NUM_STIFFNESS,))
    return ctrl.k_min + (ctrl.k_max - ctrl.k_min) * (k_raw + 1.0) / 2.0

  _aff_exempt: tuple[int, ...] = (0, 5, 6)  # atomic, open, close always score 1

  def primitive_affordance(
    self, data: mjx.Data, info: dict, prim_id, params, stiffness
  ) -> jax.Array:
    cfg = self.config
    points, mask, tau = self.keypoints(data, info)
    point = reach_point(prim_id, params, cfg.primitives) + self.primitive_origin(info)
    a_pos = affordance.position_affordance(
      point, points[prim_id], mask[prim_id], tau[prim_id], cfg.aff_scale
    )
    unscored = 1.0  # MAPLE's affordance of a primitive no keypoint scores
    if self.method.coupling:
      ctrl = cfg.controller
      a_k = affordance.stiffness_affordance(
        stiffness, ctrl.k_min, ctrl.k_max, cfg.stiffness_aff_scale
      )
      if cfg.coupling_tax:
        tax_w = cfg.coupling_weight if cfg.coupling_tax_weight is None else cfg.coupling_tax_weight
        a = affordance.taxed_affordance(a_pos, a_k, tax_w)
      else:
        a_bonus = None  # MAPLE's box for the bonus too
        if cfg.coupling_box_scale != 1.0 or cfg.coupling_box_decay is not None:
          decay = cfg.aff_scale if cfg.coupling_box_decay is None else cfg.coupling_box_decay
          a_bonus = affordance.position_affordance(
            point, points[prim_id], mask[prim_id], tau[prim_id] * cfg.coupling_box_scale, decay
          )
        a = affordance.coupled_affordance(a_pos, a_k, cfg.coupling_weight, a_bonus)
      if cfg.coupling_unscored_bonus:
        unscored = affordance.coupled_affordance(jnp.ones(()), a_k, cfg.coupling_weight)
      elif cfg.couple_unscored:
        unscored = affordance.unscored_coupled_affordance(a_k, cfg.coupling_weight)
    else:
      a = a_pos
    exempt = jnp.isin(prim_id, jnp.asarray(self._aff_exempt))
    return jnp.where(exempt, unscored, a)

  # ---- stepping -------------------------------------------------------------------------------
  def control_step(
    self, state: State, action: jax.Array, *, record_ctrl: bool = False
  ) -> State | tuple[State, jax.Array]:
    """One control step. ``action`` is latched only when ``info['needs_action']``.

    ``record_ctrl=True`` (MJX backend) also returns the actuator controls of every substep,
    ``[n_substeps, nu]``: ``impjax bench`` replays them through plain ``mjx.step`` to time the
    same trajectory without the controller.

    Phases (each a method, reading and updating this step's copies of ``info``/``metrics``):
    latch a new primitive, primitive command -> setpoint, physics substeps (with the
    instability guard), adaptive stiffness, episode bookkeeping and reward.
    """
    if record_ctrl and self._c_physics is not None:
      raise ValueError("record_ctrl needs the MJX backend")
    info = dict(state.info)
    metrics = dict(state.metrics)
    data = state.data
    m = self.randomized_model(info)
    pos, rot = self.ee_pose(data)
    yaw = yaw_of(rot)
    self._latch_primitive(data, info, metrics, action, pos, yaw)
    command = self._primitive_setpoint(info, pos, yaw)
    new_data, fmax, ctrls, stable = self._physics_substeps(m, data, info, command, record_ctrl)
    self._adapt_stiffness(new_data, info)
    new_state = self._bookkeeping(new_data, info, metrics, command, stable, fmax)
    return (new_state, ctrls) if record_ctrl else new_state

  def _latch_primitive(
    self, data: mjx.Data, info: dict, metrics: dict, action: jax.Array, pos, yaw
  ) -> None:
    """Latch a new primitive where the previous one finished (``info['needs_action']``)."""
    latch = info["needs_action"]
    prim_id, params, clipped = self.decode_action(action)
    k0 = self.initial_stiffness(prim_id, params)
    aff = self.primitive_affordance(data, info, prim_id, params, k0)
    new_prim = start_primitive(prim_id, params, pos - self.primitive_origin(info), yaw)
    select = lambda a, b: jax.tree.map(lambda x, y: jnp.where(latch, x, y), a, b)
    info["prim"] = select(new_prim, info["prim"])
    info["stiffness"] = jnp.where(latch, k0, info["stiffness"])
    info["affordance"] = jnp.where(latch, aff, info["affordance"])
    info["setpoint"] = jnp.where(latch, pos, info["setpoint"])
    info["setpoint_yaw"] = jnp.where(latch, yaw, info["setpoint_yaw"])
    info["prim_max_force"] = jnp.where(latch, 0.0, info["prim_max_force"])
    info["prim_sampled_force"] = jnp.where(latch, 0.0, info["prim_sampled_force"])
    metrics["clipped_params"] = metrics["clipped_params"] + jnp.where(latch, clipped, 0.0)
    metrics["num_primitives"] = metrics["num_primitives"] + latch

  def _primitive_setpoint(self, info: dict, pos, yaw):
    """Primitive logic -> waypoint -> setpoint (and gripper command); returns the command."""
    cfg = self.config
    ctrl_cfg = cfg.controller
    origin = self.primitive_origin(info)
    command, prim_state = primitive_command(info["prim"], pos - origin, yaw, cfg.primitives)
    info["prim"] = prim_state
    lim = cfg.primitives.position_limits
    waypoint = jnp.clip(command.waypoint, jnp.asarray(lim[0]), jnp.asarray(lim[1])) + origin
    interpolate = ctrl_cfg.interpolate and self.method.interpolate
    if interpolate:
      setpoint = interpolate_setpoint(info["setpoint"], waypoint, ctrl_cfg.max_pos_step)
      dyaw = wrap_angle(command.yaw - info["setpoint_yaw"])
      setpoint_yaw = info["setpoint_yaw"] + jnp.clip(
        dyaw, -ctrl_cfg.max_yaw_step, ctrl_cfg.max_yaw_step
      )
    else:
      setpoint, setpoint_yaw = waypoint, command.yaw
    info["setpoint"], info["setpoint_yaw"] = setpoint, setpoint_yaw
    info["gripper_closed"] = jnp.where(
      command.gripper > 0, 1.0, jnp.where(command.gripper < 0, 0.0, info["gripper_closed"])
    )
    return command

  def _physics_substeps(
    self, m: mjx.Model, data: mjx.Data, info: dict, command, record_ctrl: bool
  ) -> tuple[mjx.Data, jax.Array, Any, jax.Array]:
    """Physics substeps with the impedance controller on fresh kinematics, then the
    instability guard. Returns (new data, substep max force, recorded ctrls or None, stable);
    ``info['energy']`` is this step's consumed energy."""
    cfg = self.config
    grip_rate = cfg.gripper_speed * cfg.sim_dt

    def substep(carry, _):
      d, grip, energy, fmax = carry
      grip = jnp.clip(grip - command.gripper * grip_rate, 0.0, FINGER_OPEN)

      def controller(dd):
        tau = self.arm_torque(m, dd, info)
        c = jnp.zeros(self._mj_model.nu).at[self._arm_act].set(tau)
        return c.at[self._finger_act].set(grip)

      d, c = physics.step_with_controller(m, d, controller)
      energy = energy + consumed_energy(c[self._arm_act], d.qvel[self._arm_dof], cfg.sim_dt)
      fmax = jnp.maximum(fmax, self.interaction_force(d))
      return (d, grip, energy, fmax), (c if record_ctrl else None)

    ctrls = None
    if self._c_physics is None:
      carry0 = (data, info["gripper_ctrl"], jnp.zeros(()), jnp.zeros(()))
      (new_data, grip, energy, fmax), ctrls = jax.lax.scan(
        substep, carry0, None, length=self.n_substeps
      )
    else:
      new_data, grip, energy, fmax, c_state = self._c_control_physics(
        m, data, info, command.gripper * grip_rate
      )

    # Instability guard: keep the last good data, end the episode, never propagate NaN.
    finite = jnp.all(jnp.isfinite(new_data.qpos)) & jnp.all(jnp.isfinite(new_data.qvel))
    stable = finite & jnp.all(jnp.abs(new_data.qvel) < cfg.max_qvel)
    new_data = jax.tree.map(lambda a, b: jnp.where(stable, a, b), new_data, data)
    if self._c_physics is not None:
      info["c_state"] = jnp.where(stable, c_state, info["c_state"])
    fmax = jnp.where(stable, fmax, 0.0)
    energy = jnp.where(stable, energy, 0.0)
    info["gripper_ctrl"] = grip
    info["energy"] = energy
    info["prim_max_force"] = jnp.maximum(info["prim_max_force"], fmax)
    # Rewards see the force once per control step (MAPLE's sensor, sampled on the policy
    # step); the max_contact_force metric keeps the substep maximum.
    if self.reward_uses_sampled_force:
      sampled = jnp.where(stable, self.interaction_force(new_data), 0.0)
      info["prim_sampled_force"] = jnp.maximum(info["prim_sampled_force"], sampled)
    return new_data, fmax, ctrls, stable

  def _adapt_stiffness(self, new_data: mjx.Data, info: dict) -> None:
    """Adaptive stiffness from this control step's feedback error and consumed energy."""
    cfg = self.config
    ctrl_cfg = cfg.controller
    pos2, rot2 = self.ee_pose(new_data)
    error = jnp.concatenate(
      [info["setpoint"] - pos2, jnp.atleast_1d(wrap_angle(info["setpoint_yaw"] - yaw_of(rot2)))]
    )
    if ctrl_cfg.adaptive and self.method.adaptive:
      info["stiffness"] = adaptive_stiffness_step(
        info["stiffness"],
        error,
        info["energy"],
        beta=info["beta"],
        gamma=info["gamma"],
        dt=cfg.control_dt,
        k_min=ctrl_cfg.k_min,
        k_max=ctrl_cfg.k_max,
      )

  def _bookkeeping(
    self, new_data: mjx.Data, info: dict, metrics: dict, command, stable, fmax
  ) -> State:
    """Episode bookkeeping (the horizon counts low-level steps, as MAPLE), reward, metrics."""
    cfg = self.config
    steps = info["steps"] + 1
    info["steps"] = steps
    out_of_time = steps >= cfg.horizon
    prim_done = command.done | out_of_time | ~stable
    done = out_of_time | ~stable
    info["primitive_done"] = prim_done
    # MAPLE drops a primitive that overran the horizon; an unstable one is dropped too.
    info["transition_valid"] = prim_done & stable & (command.done | ~out_of_time)
    info["needs_action"] = prim_done

    env_reward, success, task_info = self._task_reward(new_data, info)
    info.update(task_info)
    info["last_reward"] = env_reward
    reward = env_reward * cfg.reward_scale + affordance.affordance_penalty(
      info["affordance"], cfg.aff_penalty
    )
    metrics["success"] = jnp.maximum(metrics["success"], success)
    metrics["max_contact_force"] = jnp.maximum(metrics["max_contact_force"], fmax)
    metrics["unstable"] = jnp.maximum(metrics["unstable"], 1.0 - stable)
    obs = self._obs(new_data, info)
    return State(
      data=new_data,
      obs=obs,
      reward=jnp.where(prim_done & stable, reward, 0.0),
      done=done.astype(jnp.float32),
      metrics=metrics,
      info=info,
    )

  def _c_control_physics(
    self, m: mjx.Model, data: mjx.Data, info: dict, grip_step: jax.Array
  ) -> tuple[mjx.Data, jax.Array, jax.Array, jax.Array, jax.Array]:
    """The substeps of ``control_step`` in MuJoCo C (backend "c").

    Same controller, gripper ramp, energy and contact force as the MJX scan. Then one
    ``mjx.forward`` builds the data the tasks read, laid out as the MJX step leaves it:
    kinematics, contacts and efc forces of the last substep's start state, with qpos/qvel
    after it (``step_with_controller`` integrates after ``mj_step1``; a forward of the final
    qpos instead would lead MJX's EE readout by one substep, ~1 mm at reach speed, and shift the
    adaptive law). Returns (data, grip, energy, fmax, c_state).
    """
    fields = {f: getattr(m, f) for f in self.randomized_model_fields}
    out = self._c_physics.env_substeps(
      info["c_state"],
      info["setpoint"],
      info["setpoint_yaw"],
      info["stiffness"],
      info["gripper_ctrl"],
      grip_step,
      eq_active=data.eq_active,
      fields=fields,
      qpos=data.qpos,
      qvel=data.qvel,
    )
    new_data = data.replace(
      qpos=out["qpos_prev"],
      qvel=out["qvel_prev"],
      ctrl=out["ctrl"],
      time=data.time + (self.n_substeps - 1) * self.config.sim_dt,
    )
    new_data = mjx.forward(m, new_data)
    new_data = new_data.replace(
      qpos=out["qpos"], qvel=out["qvel"], time=new_data.time + self.config.sim_dt
    )
    return new_data, out["grip"], out["energy"], out["fmax"], out["state"]

  def step(self, state: State, action: jax.Array) -> State:
    """One whole primitive call (up to the longest primitive's call limit of control steps)."""
    info = dict(state.info)
    info["needs_action"] = jnp.array(True)
    state = state.replace(info=info)

    def body(carry, _):
      s, active = carry
      nxt = self.control_step(s, action)
      s = jax.tree.map(lambda a, b: jnp.where(active, a, b), nxt, s)
      active = active & ~nxt.info["primitive_done"]
      return (s, active), None

    (state, _), _ = jax.lax.scan(body, (state, jnp.array(True)), None, length=self._max_calls)
    return state

"""Door, Wipe and Cleanup: physics sanity, randomisation, scripted and random success, task
mechanics (Door's latch, Wipe's contact-only wiping and its stiffness-force relation).

MJX compiles slowly on CPU (~45 s per jitted control step), so each task compiles exactly two
functions, shared by every test through ``harness(task)``: ``reset`` (at XLA optimisation level
0: it runs once per batch, so its compile time is what matters) and ``control_step``, both
vmapped over the same 32 envs. Scripted and random policies run through
``impjax.scripted.rollout_control`` (one control step per call; an env starts its next
primitive as soon as the last one finished).
"""

from __future__ import annotations

import functools
import os

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from conftest import RUN_HEAVY_COMPILE

import envs_mjx
from envs_mjx import cleanup as cleanup_task
from envs_mjx import door as door_task
from envs_mjx import wipe as wipe_task
from envs_mjx.base import ASSET_DIR
from impjax import scripted as S
from impjax.render import FAST_COMPILE

NUM_ENVS = 32
TASKS = ("door", "wipe", "cleanup")
RANDOM_CALLS = 50


class Harness:
  """One task's env, its two compiled functions and cached rollouts."""

  def __init__(self, task: str):
    self.task = task
    self.env = envs_mjx.make(task)
    keys = jax.random.split(jax.random.PRNGKey(7), NUM_ENVS)
    self.reset = jax.jit(jax.vmap(self.env.reset)).lower(keys).compile(FAST_COMPILE)
    # Hundreds of control steps per task: XLA's default level, not the suite's level 0.
    self.control = jax.jit(jax.vmap(self.env.control_step), compiler_options=RUN_HEAVY_COMPILE)
    self.initial = self.reset(keys)

  def rollout(self, policy, max_steps: int | None = None, on_step=None):
    return S.rollout_control(self.env, self.initial, policy, self.control, max_steps, on_step)

  @functools.cached_property
  def scripted(self):
    return self.rollout(S.ScriptPolicy(self.env, S.SCRIPTS[self.task](self.env)))

  @functools.cached_property
  def random(self):
    """Random calls until every env made RANDOM_CALLS of them (past the horizon each control
    step is one call); success is read at the horizon."""
    env = self.env
    policy = S.random_policy(env, np.random.default_rng(0))
    seen = {"finite": True, "success_at_horizon": None}

    def check(states):
      seen["finite"] &= bool(np.all(np.isfinite(S._np(states.data.qpos))))
      seen["finite"] &= bool(np.all(np.isfinite(S._np(states.obs))))
      steps = S._np(states.info["steps"])
      if seen["success_at_horizon"] is None and np.all(steps >= env.config.horizon):
        seen["success_at_horizon"] = S._np(states.metrics["success"])

    states = self.initial
    for _ in range(env.config.horizon + RANDOM_CALLS):
      if np.all(S._np(states.metrics["num_primitives"]) >= RANDOM_CALLS):
        break
      states = S.rollout_control(env, states, policy, self.control, 1, check)
    return states, seen


@functools.cache
def harness(task: str) -> Harness:
  return Harness(task)


def _objects(h: Harness, states) -> np.ndarray:
  """(B, K, 3) positions that must stay in the scene."""
  env, d = h.env, states.data
  ee = S._np(d.site_xpos[:, env._site])[:, None]
  if h.task == "door":
    return np.concatenate([ee, S._np(d.site_xpos[:, env._grip_site])[:, None]], 1)
  if h.task == "cleanup":
    bodies = [env._can_body, env._jello_body]
    return np.concatenate([ee, S._np(d.xpos[:, bodies])], 1)
  return ee


# ---- generic ---------------------------------------------------------------------------------
def test_registered():
  assert set(TASKS) <= set(envs_mjx.names())
  for task in TASKS:
    assert envs_mjx.default_config(task).skills


@pytest.mark.parametrize("task", ("lift", *TASKS))
def test_control_step_overrides_keep_the_base_signature(task):
  """A task that wraps `control_step` keeps its keyword arguments (`impjax bench`'s replay row
  calls it with `record_ctrl=True`); Door's wrapper once dropped it."""
  import importlib
  import inspect

  from envs_mjx.base import PandaPrimitiveEnv

  module = importlib.import_module(envs_mjx._module(task))
  cls = next(
    c for c in vars(module).values()
    if isinstance(c, type) and issubclass(c, PandaPrimitiveEnv) and c is not PandaPrimitiveEnv
  )  # fmt: skip
  base = inspect.signature(PandaPrimitiveEnv.control_step).parameters
  assert inspect.signature(cls.control_step).parameters.keys() == base.keys()


@pytest.mark.parametrize("task", TASKS)
def test_random_calls_stay_finite_and_in_scene(task):
  h = harness(task)
  states, seen = h.random
  assert np.all(S._np(states.metrics["num_primitives"]) >= RANDOM_CALLS)
  assert seen["finite"]
  assert np.mean(S._np(states.metrics["unstable"])) <= 0.05
  pos = _objects(h, states)
  assert np.all(np.abs(pos[..., :2]) < 0.6), pos[..., :2].max()
  assert np.all((pos[..., 2] > 0.7) & (pos[..., 2] < 1.4))
  if task == "door":
    hinge = S._np(states.data.qpos[:, h.env._hinge_q])
    assert np.all((hinge > -0.05) & (hinge < 1.85))


@pytest.mark.parametrize("task", TASKS)
def test_random_policy_rarely_succeeds(task):
  _, seen = harness(task).random
  assert seen["success_at_horizon"] is not None
  assert np.mean(seen["success_at_horizon"]) <= 0.05


@pytest.mark.parametrize("task", TASKS)
def test_reset_randomises_each_env(task):
  h = harness(task)
  info = h.initial.info
  for key in ("table_friction", "table_dz"):
    assert np.std(S._np(info[key])) > 1e-3, key
  pos = _objects(h, h.initial)
  assert np.all(np.std(pos, axis=0) > 1e-3)  # EE (initial posture noise) and objects
  if task == "door":
    assert np.std(S._np(info["door_yaw"])) > 1e-2
    assert np.all(np.std(S._np(info["door_pos"]), axis=0) > 1e-3)
    # The analytic grip point (used by the success test) is where the simulated lever is.
    grip = S._np(h.initial.data.site_xpos[:, h.env._grip_site])
    np.testing.assert_allclose(S._np(info["handle0"]), grip, atol=1e-4)
  if task == "wipe":
    markers = S._np(info["markers"])
    assert np.std(markers[:, 0, :2], axis=0).min() > 1e-2
    # One connected path: consecutive markers 5 mm apart, inside the stain region.
    step = np.linalg.norm(np.diff(markers[..., :2], axis=1), axis=-1)
    assert np.all(step < 0.0051)
    assert np.allclose(markers[..., 2], S._np(info["table_z"])[:, None])


@pytest.mark.parametrize("task", TASKS)
def test_keypoints_shapes(task):
  h = harness(task)
  one = jax.tree.map(lambda x: x[0], h.initial)
  points, mask, tau = jax.eval_shape(h.env.keypoints, one.data, one.info)
  assert points.shape[0] == 7 and points.shape[2] == 3
  assert mask.shape == points.shape[:2] and tau.shape == (7, 3)


@pytest.mark.parametrize("task,threshold", [("door", 0.8), ("wipe", 0.6), ("cleanup", 0.8)])
def test_scripted_solution_succeeds(task, threshold):
  states = harness(task).scripted
  assert np.mean(S._np(states.metrics["success"])) >= threshold
  assert np.all(S._np(states.info["steps"]) <= harness(task).env.config.horizon)


# The stages a scripted solution leaves behind where it succeeded (its last calls keep them).
FINAL_STAGES = {
  "door": ("door_open_10deg",),
  "wipe": ("wiped_half", "wiped_90pct", "wiped_97pct"),
  "cleanup": ("jello_at_target", "can_in_bin"),
}


@pytest.mark.parametrize("task", TASKS)
def test_task_stages_start_unreached_and_stay_reached_after_a_scripted_success(task):
  h = harness(task)
  start = jax.device_get(jax.vmap(h.env.task_stages)(h.initial))
  assert start and not any(np.any(v) for v in start.values())
  end = jax.device_get(jax.vmap(h.env.task_stages)(h.scripted))
  success = S._np(h.scripted.metrics["success"]) > 0.5
  for name in FINAL_STAGES[task]:
    assert np.all(end[name][success]), name
  if task == "cleanup":  # success is exactly both of them (the can and the box stay put)
    np.testing.assert_array_equal(success, end["jello_at_target"] & end["can_in_bin"])


# ---- Door ------------------------------------------------------------------------------------
def test_door_stays_shut_unless_the_latch_is_released():
  h = harness("door")
  env = h.env
  script = S.SCRIPTS["door"](env)
  # Same grasp and pulls, but the lever is never turned: pull along the arc with lever up.
  pull = [S.Call("reach_osc", _arc(q), c.stiffness) for q, c in zip((0.35, 0.75), script[2:4])]
  states = h.rollout(S.ScriptPolicy(env, [script[0], *pull]))
  hinge = S._np(states.data.qpos[:, env._hinge_q])
  lever = S._np(states.data.qpos[:, env._handle_q])
  assert np.all(lever < door_task.LATCH_RELEASE)
  assert np.all(hinge < 0.05), hinge.max()
  assert np.all(S._np(states.metrics["success"]) == 0)
  # The scripted solution turns the lever first, and the door opens.
  opened = S._np(h.scripted.data.qpos[:, env._hinge_q])
  assert np.mean(opened > door_task.DOOR_SUCCESS) >= 0.8


def test_door_grip_point_matches_simulation():
  """The analytic lever geometry the scripts and success use, on an opened door."""
  h = harness("door")
  s, env = h.scripted, h.env
  hinge, lever = s.data.qpos[:, env._hinge_q], s.data.qpos[:, env._handle_q]
  grip = jax.vmap(env.grip_point)(s.info["door_pos"], s.info["door_yaw"], hinge, lever)
  # site_xpos comes from the last substep's kinematics, qpos is one integration later: 1 mm.
  np.testing.assert_allclose(S._np(grip), S._np(s.data.site_xpos[:, env._grip_site]), atol=1e-3)


def _arc(hinge: float):
  def fn(e, s):
    grip = jax.vmap(lambda p, y: e.grip_point(p, y, hinge, 0.0))
    return S._np(grip(s.info["door_pos"], s.info["door_yaw"]))

  return fn


# ---- Wipe ------------------------------------------------------------------------------------
WIPE_GROUPS = {"hover": slice(0, 10), "soft": slice(10, 21), "stiff": slice(21, 32)}


@functools.cache
def wipe_probe():
  """One batch, three groups: strokes along the path hovering 3 cm up (no contact; K_z = 300),
  pressed strokes with K_z = 10 and pressed strokes with K_z = 300."""
  h = harness("wipe")
  env = h.env
  hover = np.zeros(NUM_ENVS, bool)
  hover[WIPE_GROUPS["hover"]] = True
  kz = np.full(NUM_ENVS, 10.0)
  kz[WIPE_GROUPS["stiff"]] = 300.0
  kz[hover] = 300.0  # holds the hover height
  stiff = np.stack(
    [np.full(NUM_ENVS, 250.0), np.full(NUM_ENVS, 250.0), kz, np.full(NUM_ENVS, 150.0)], -1
  )

  def stroke(j):
    def fn(e, s):
      m, z = S._np(s.info["markers"]), S._np(s.info["table_z"])
      p = S._stroke(S.ee_pos(e, s), m[:, (j + 1) * 20, :2], z)
      p[hover, 2] = z[hover] + 0.03  # start 3 cm up and stay level
      p[hover, 5] = 0.0
      return p

    return fn

  first = S.SCRIPTS["wipe"](env)[0]
  script = [first] + [S.Call("push", stroke(j), stiff) for j in range(3)]
  return h.rollout(S.ScriptPolicy(env, script), on_step=_record_force_peaks)


WIPE_FORCE_PEAKS = {"sampled": 0.0, "substep": 0.0}  # per env, over wipe_probe's rollout


def _record_force_peaks(states):
  for key, name in (("sampled", "prim_sampled_force"), ("substep", "prim_max_force")):
    WIPE_FORCE_PEAKS[key] = np.maximum(WIPE_FORCE_PEAKS[key], S._np(states.info[name]))


def test_wipe_markers_disappear_only_under_contact():
  states = wipe_probe()
  alive = S._np(states.info["alive"]).sum(-1)
  force = S._np(states.metrics["max_contact_force"])
  g = WIPE_GROUPS
  assert np.all(alive[g["hover"]] == wipe_task.NUM_MARKERS)
  assert np.all(force[g["hover"]] == 0.0)
  # Pressed strokes along 60 markers wipe many of them (K_z = 10 barely presses: not checked).
  assert np.all(alive[g["stiff"]] < wipe_task.NUM_MARKERS - 20)
  # The scripted solution wipes (under contact) everything in most envs.
  assert np.mean(S._np(harness("wipe").scripted.info["alive"]).sum(-1) == 0) >= 0.6


def test_wipe_samples_the_force_once_per_control_step_and_other_tasks_do_not():
  """Wipe's per-control-step force sample (its reward's force term) is the end state's force:
  nonzero under pressed strokes, never above the substep maximum. Door's reward does not read
  it, so it is not computed there (stays 0) while the substep maximum is (read from the
  episode's `max_contact_force`: past the horizon each control step latches a new primitive,
  whose `prim_max_force` then covers that one step only)."""
  wipe_probe()
  sampled, substep = WIPE_FORCE_PEAKS["sampled"], WIPE_FORCE_PEAKS["substep"]
  stiff = WIPE_GROUPS["stiff"]
  assert np.all(sampled[stiff] > 0) and np.all(sampled <= substep + 1e-4)
  door, _ = harness("door").random
  assert np.all(S._np(door.info["prim_sampled_force"]) == 0.0)
  assert np.any(S._np(door.metrics["max_contact_force"]) > 0)


def test_wipe_lower_kz_gives_lower_force():
  force = S._np(wipe_probe().metrics["max_contact_force"])
  soft, stiff = force[WIPE_GROUPS["soft"]], force[WIPE_GROUPS["stiff"]]
  assert np.all(soft > 0) and np.all(stiff > 0)
  assert soft.mean() < 0.7 * stiff.mean(), (soft.mean(), stiff.mean())


def test_lift_grasp_range_keeps_the_pads_between_table_and_cube_top():
  """The grasp's height range, from the MJCF alone (MuJoCo C): at its bottom the fingertips
  clear the table; at its top the pads still overlap a resting cube by half their height.
  MAPLE's 0.80-0.85 m (fingertips 1.2 cm into the table; pads 2 mm over the cube's top at
  0.85) fails both."""
  m = mujoco.MjModel.from_xml_path(os.path.join(ASSET_DIR, "lift.xml"))
  d = mujoco.MjData(m)
  mujoco.mj_forward(m, d)  # the home pose: the hand points down
  site_z = d.site("grip_site").xpos[2]
  pad_half = m.geom("left_pad").size[2]
  pad_low = min(d.geom(g).xpos[2] - site_z for g in ("left_pad", "right_pad")) - pad_half
  table = d.geom("table_top").xpos[2]
  cube_top = table + 2 * m.geom("cube").size[2]
  low, high = envs_mjx.default_config("lift").primitives.grasp_push_xyz_bounds
  assert low[2] + pad_low >= table + 0.002  # fingertips above the table
  assert cube_top - (high[2] + pad_low) >= pad_half - 1e-9  # half the pads on the cube


def test_wipe_robot_is_the_panda_arm():
  """panda_wipe.xml copies panda.xml's arm; only the hand differs."""
  lift = mujoco.MjModel.from_xml_path(os.path.join(ASSET_DIR, "scene.xml"))
  wipe = mujoco.MjModel.from_xml_path(os.path.join(ASSET_DIR, "wipe.xml"))
  for i in range(1, 8):
    a, b = lift.body(f"link{i}"), wipe.body(f"link{i}")
    for field in ("pos", "quat", "mass", "inertia", "ipos", "iquat"):
      np.testing.assert_allclose(getattr(a, field), getattr(b, field), err_msg=f"link{i}.{field}")
    ja, jb = lift.joint(f"joint{i}"), wipe.joint(f"joint{i}")
    np.testing.assert_allclose(ja.range, jb.range)
    np.testing.assert_allclose(
      lift.actuator(f"tau{i}").ctrlrange, wipe.actuator(f"tau{i}").ctrlrange
    )
  assert wipe.nu == 7 and mujoco.mj_name2id(wipe, mujoco.mjtObj.mjOBJ_JOINT, "finger_joint1") < 0


# ---- Cleanup ---------------------------------------------------------------------------------
def test_cleanup_objects_start_apart_and_off_the_targets():
  h = harness("cleanup")
  env, d = h.env, h.initial.data
  can, jello = S._np(d.xpos[:, env._can_body]), S._np(d.xpos[:, env._jello_body])
  assert np.all(
    np.linalg.norm(can[:, :2] - jello[:, :2], axis=-1) >= cleanup_task.MIN_SEPARATION - 1e-6
  )
  assert np.all(S._np(jax.vmap(env.in_bin)(d, h.initial.info)) == 0)
  assert np.all(S._np(jax.vmap(env.jello_to_target)(d)) > cleanup_task.TARGET_RADIUS)


def test_wipe_table_is_slippery_as_maples():
  """MAPLE's Wipe friction: table ~0.03 (randomised low), tool 0.001; MuJoCo takes the max."""
  h = harness("wipe")
  friction = S._np(h.initial.info["table_friction"])
  lo, hi = wipe_task.TABLE_FRICTION
  assert np.all((friction >= lo) & (friction <= hi)) and hi <= 0.05
  assert friction.std() > 0  # still randomised per env
  assert h.env.mj_model.geom("wipe_tool").friction[0] <= 0.001
  # The other tasks keep the generic range.
  assert envs_mjx.default_config("lift").table_friction[0] >= 0.5


def test_wipe_force_term_uses_the_per_control_step_sample():
  """A substep spike above the limit that the control-step sample does not see costs nothing."""
  h = harness("wipe")
  env = h.env
  one = jax.tree.map(lambda x: x[0], h.initial)
  reward = jax.jit(lambda d, i: env._task_reward(d, i)[0])

  def with_forces(substep_max, sampled):
    info = {**one.info, "prim_max_force": np.float32(substep_max)}
    info["prim_sampled_force"] = np.float32(sampled)
    return float(reward(one.data, info))

  calm = with_forces(10.0, 10.0)
  assert with_forces(100.0, 10.0) == pytest.approx(calm)
  # The sampled force above the limit is penalised: -0.01 F (normalised by 1.5).
  assert with_forces(100.0, 100.0) == pytest.approx(calm - 0.01 * 100.0 / 1.5, abs=1e-5)


def _door_affordance(h):
  """``aff(env, primitive name, K)`` of a zero-parameter call from Door's first initial state,
  and K_max, K_min on every axis."""
  one = jax.tree.map(lambda x: x[0], h.initial)
  params = jax.numpy.zeros(h.env.max_param_dim)
  ctrl = h.env.config.controller
  stiff, soft = jax.numpy.full((4,), ctrl.k_max), jax.numpy.full((4,), ctrl.k_min)
  names = dict(zip(h.env.primitive_names, h.env._skill_ids))

  def aff(env, name, k):
    return float(
      env.primitive_affordance(one.data, one.info, jax.numpy.int32(names[name]), params, k)
    )

  return aff, stiff, soft


def test_unscored_primitives_pay_for_stiffness_only_when_coupled():
  """Door's atomic, reach_osc and open have no keypoint (affordance 1, MAPLE's). With
  ``couple_unscored`` (the default) a stiff call scores ``1 - w tanh(1)`` and a compliant one
  1; the scored grasp is the same either way."""
  h = harness("door")
  coupled = envs_mjx.make("door", couple_unscored=True, coupling_weight=0.1)
  uncoupled = envs_mjx.make("door", couple_unscored=False, coupling_weight=0.1)
  assert h.env.config.couple_unscored  # the default
  aff, stiff, soft = _door_affordance(h)
  for name in ("atomic", "reach_osc", "open"):
    assert aff(uncoupled, name, stiff) == 1.0
    assert aff(coupled, name, stiff) == pytest.approx(1 - 0.1 * np.tanh(1.0), abs=1e-6)
    assert aff(coupled, name, soft) == pytest.approx(1.0)
    assert aff(h.env, name, stiff) == pytest.approx(1 - 0.3 * np.tanh(1.0), abs=1e-6)
  assert aff(coupled, "grasp", stiff) == pytest.approx(aff(uncoupled, "grasp", stiff))
  assert aff(uncoupled, "grasp", stiff) < 1.0  # the zero-parameter grasp is off the handle
  # A smaller, steeper box for the bonus (coupling_tax off): the grasp far off the handle keeps
  # part of MAPLE's-box bonus (a_pos 0.25) but none of this one, and never scores below MAPLE.
  bonus = envs_mjx.make("door", coupling_tax=False)
  near = envs_mjx.make("door", coupling_tax=False, coupling_box_scale=0.5, coupling_box_decay=100.0)
  maple = envs_mjx.make("door", method="maple")
  assert aff(maple, "grasp", soft) < aff(bonus, "grasp", soft)
  assert aff(near, "grasp", soft) == pytest.approx(aff(maple, "grasp", soft), abs=1e-6)
  assert aff(near, "atomic", stiff) == pytest.approx(aff(h.env, "atomic", stiff))


def test_cleanup_reward_is_maples():
  """Hand-computed MAPLE Cleanup terms: hover pays whenever grasped, and nothing is halved."""
  tz = 0.8
  common = dict(table_z=tz, in_bin=0.0, d_push=0.2)
  push = 1.0 - np.tanh(5.0 * 0.2)
  # Grasped on the table right by the bin: hover 0.5 + 0.2 beats lift 0.35 + 0.15 (...).
  can = np.array([0.0, 0.0, tz + 0.02])
  r = cleanup_task.cleanup_reward(ee=can, can=can, grasped=1.0, d_bin=0.0, **common)
  np.testing.assert_allclose(r, 0.7 + push, rtol=1e-6)
  # Not grasped: reach only, 0.1 at zero distance.
  r = cleanup_task.cleanup_reward(ee=can, can=can, grasped=0.0, d_bin=0.0, **common)
  np.testing.assert_allclose(r, 0.1 + push, rtol=1e-6)
  # In the bin with the box on target: 2, i.e. 10 a step after the x5 scale.
  r = cleanup_task.cleanup_reward(
    ee=can, can=can, grasped=0.0, d_bin=0.0, table_z=tz, in_bin=1.0, d_push=0.0
  )
  np.testing.assert_allclose(r, 2.0, rtol=1e-6)


def test_wipe_leftovers_intervention_lowers_only_late_pushes_onto_the_table_and_centroid():
  # experiments.wipe_leftovers' causal check: a push started with the markers left at most
  # `late` is moved to start 3 mm above the table over their centroid (read back through the
  # primitive library's own parameter map) and to press 3 cm; its lower aims are kept; other
  # primitives, and calls not started this step, keep their action.
  from experiments import wipe_leftovers
  from impjax.primitives.library import PUSH, reach_point

  h = harness("wipe")
  env, cfg = h.env, h.env.config.primitives
  info = jax.tree.map(lambda x: x[:4], h.initial.info)
  info["needs_action"] = info["needs_action"].at[2].set(False)  # env 2: mid-call
  k, push = env.num_primitives, env.primitive_names.index("push")
  a = np.zeros((4, env.action_size), np.float32)
  a[:, push] = 1.0
  a[:, k : k + 6] = 0.9  # high, off to a corner, stroking upwards
  a[1, push], a[1, 0] = 0.0, 1.0  # env 1: an atomic call
  a[3, k + 2] = -1.0  # env 3: already aimed at the lowest push start
  lower = jax.jit(
    jax.vmap(lambda i, x: wipe_leftovers.lowered_late_push(env, i, x, 150, 0.003, -0.03, True))
  )
  out = np.asarray(lower(info, a))
  np.testing.assert_array_equal(out[[1, 2]], a[[1, 2]])
  for i in (0, 3):
    one = jax.tree.map(lambda x: x[i], info)
    start = np.asarray(reach_point(PUSH, out[i, k:], cfg) + env.primitive_origin(one))
    _, centroid, _ = env.stain_stats(one)
    np.testing.assert_allclose(start[:2], np.asarray(centroid)[:2], atol=1e-6)
    assert out[i, k + 5] == pytest.approx(-0.03 / cfg.push_delta_scale[2])
    np.testing.assert_array_equal(out[i, k + 3 : k + 5], a[i, k + 3 : k + 5])
  table_z = np.asarray(info["table_z"])
  start0 = reach_point(PUSH, out[0, k:], cfg) + env.primitive_origin(
    jax.tree.map(lambda x: x[0], info)
  )
  assert float(start0[2]) == pytest.approx(table_z[0] + 0.003, abs=1e-6)
  assert out[3, k + 2] == -1.0


def test_wipe_stain_tau_narrows_the_keypoint_box_to_the_stain_left():
  # Default: MAPLE's box at every stage. stain_tau: its xy half-widths min(MAPLE's, radius of
  # the markers left + the pad's 4 cm footprint), z as MAPLE's; here with all 150 markers and
  # with only the first three left (a few mm apart: the box shrinks to about the footprint).
  h = harness("wipe")
  narrow = envs_mjx.make("wipe", stain_tau=True)
  info = jax.tree.map(lambda x: x[0], h.initial.info)
  few = {**info, "alive": info["alive"].at[3:].set(0.0)}
  for state_info in (info, few):
    _, _, tau = h.env.keypoints(None, state_info)
    np.testing.assert_allclose(np.asarray(tau), np.broadcast_to(wipe_task.AFF_TAU, (7, 3)))
    _, _, radius = narrow.stain_stats(state_info)
    _, _, tau = narrow.keypoints(None, state_info)
    want = np.minimum(np.asarray(wipe_task.AFF_TAU[:2]), float(radius) + narrow.tool_radius)
    np.testing.assert_allclose(np.asarray(tau)[:, :2], np.broadcast_to(want, (7, 2)), rtol=1e-6)
    np.testing.assert_allclose(np.asarray(tau)[:, 2], wipe_task.AFF_TAU[2])
  _, _, radius_few = narrow.stain_stats(few)
  assert float(radius_few) < 0.02  # three neighbouring markers: the box is the footprint's
  assert np.all(np.asarray(narrow.keypoints(None, few)[2])[:, :2] < 0.06)


def test_wipe_stain_nearest_obs_adds_the_vector_to_the_nearest_marker_left():
  # Off (SPEC's observation): as before. On: three more entries, the vector from the pad to
  # the nearest marker left in xy, found here by brute force over the markers; with two
  # markers left at known places, the nearer one; with none left, zeros.
  h = harness("wipe")
  near = envs_mjx.make("wipe", stain_nearest_obs=True)
  data = jax.tree.map(lambda x: x[0], h.initial.data)
  info = jax.tree.map(lambda x: x[0], h.initial.info)
  base_obs = np.asarray(h.env._task_obs(data, info))
  obs = np.asarray(near._task_obs(data, info))
  np.testing.assert_allclose(obs[: base_obs.size], base_obs)
  ee = np.asarray(near.ee_pose(data)[0])
  markers = np.asarray(info["markers"])
  i = np.argmin(np.linalg.norm(markers[:, :2] - ee[:2], axis=-1))
  np.testing.assert_allclose(obs[base_obs.size :], markers[i] - ee, atol=1e-6)
  alive = np.zeros(wipe_task.NUM_MARKERS, np.float32)
  alive[[0, 149]] = 1.0
  two = {**info, "alive": jnp.asarray(alive)}
  j = (
    0
    if np.linalg.norm(markers[0, :2] - ee[:2]) < np.linalg.norm(markers[149, :2] - ee[:2])
    else 149
  )
  np.testing.assert_allclose(
    np.asarray(near.nearest_marker(jnp.asarray(ee), two)), markers[j] - ee, atol=1e-6
  )
  none = {**info, "alive": jnp.zeros(wipe_task.NUM_MARKERS)}
  np.testing.assert_array_equal(np.asarray(near.nearest_marker(jnp.asarray(ee), none)), 0.0)


def test_coupling_tax_prices_stiffness_alike_on_every_primitive():
  """``coupling_tax`` (the default since session 33, weight 0.1 on placed calls): the scored
  grasp scores MAPLE's a_pos at K_min and a_pos (1 - 0.1 tanh 1) at K_max (no bonus); the
  unscored calls keep 1 - w (1 - a_K) with coupling_weight's 0.3. Off, the bonus
  a_pos (1 + 0.3 a_K); with the weight None, the tax at coupling_weight (its records before
  the weight was recorded)."""
  h = harness("door")
  bonus = envs_mjx.make("door", coupling_tax=False)
  tax03 = envs_mjx.make("door", coupling_tax_weight=None)
  maple = envs_mjx.make("door", method="maple")
  assert h.env.config.coupling_tax and h.env.config.coupling_tax_weight == 0.1  # the default
  aff, stiff, soft = _door_affordance(h)
  a_pos = aff(maple, "grasp", soft)
  assert a_pos > 0.05  # the zero-parameter grasp is scored, so the check below can fail
  assert aff(bonus, "grasp", soft) == pytest.approx(1.3 * a_pos, rel=1e-5)
  assert aff(h.env, "grasp", soft) == pytest.approx(a_pos, rel=1e-5)
  assert aff(h.env, "grasp", stiff) == pytest.approx(a_pos * (1 - 0.1 * np.tanh(1.0)), rel=1e-5)
  assert aff(tax03, "grasp", soft) == pytest.approx(a_pos, rel=1e-5)
  assert aff(tax03, "grasp", stiff) == pytest.approx(a_pos * (1 - 0.3 * np.tanh(1.0)), rel=1e-5)
  for name in ("atomic", "reach_osc", "open"):
    for k in (soft, stiff):
      assert aff(h.env, name, k) == pytest.approx(aff(bonus, name, k), abs=1e-6)
      assert aff(tax03, name, k) == pytest.approx(aff(bonus, name, k), abs=1e-6)
  assert aff(h.env, "reach_osc", stiff) == pytest.approx(1 - 0.3 * np.tanh(1.0), abs=1e-6)


def test_unscored_bonus_scores_unscored_primitives_as_placed_ones():
  """``coupling_unscored_bonus``: atomic, reach_osc and open score as a placed call,
  ``1 + w a_K`` (1.3 at K_min, 1 + w (1 - tanh 1) at K_max for w = 0.3), never below MAPLE's 1;
  the scored grasp is unchanged."""
  h = harness("door")
  placed_bonus = envs_mjx.make("door", coupling_tax=False)
  bonus = envs_mjx.make("door", coupling_tax=False, coupling_unscored_bonus=True)
  assert not h.env.config.coupling_unscored_bonus  # off by default
  aff, stiff, soft = _door_affordance(h)
  for name in ("atomic", "reach_osc", "open"):
    assert aff(bonus, name, soft) == pytest.approx(1.3, abs=1e-6)
    assert aff(bonus, name, stiff) == pytest.approx(1 + 0.3 * (1 - np.tanh(1.0)), abs=1e-6)
  for k in (soft, stiff):
    assert aff(bonus, "grasp", k) == pytest.approx(aff(placed_bonus, "grasp", k), abs=1e-6)

"""Primitives on the Lift scene: reaching accuracy, a scripted lift, the keypoint box (compliance
against force: test_tasks, Wipe)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs_mjx
from impjax.primitives import GRASP, REACH

N = 32


def _norm(x, bounds):
  lo, hi = np.asarray(bounds[0]), np.asarray(bounds[1])
  return 2.0 * (x - lo) / (hi - lo) - 1.0


def _action(env, prim_name, position_params, k_norm=None):
  """MAPLE-layout actions for a batch: one-hot primitive, position params, then stiffness."""
  n, p = env.num_primitives, position_params.shape[1]
  a = np.zeros((position_params.shape[0], env.action_size), np.float32)
  a[:, env.primitive_names.index(prim_name)] = 1.0
  a[:, n : n + p] = position_params
  if k_norm is not None:
    a[:, n + p : n + p + 4] = k_norm
  return jnp.asarray(a)


def _origin(state) -> np.ndarray:
  """The primitives' frame origins of a batch (Lift's default "table" frame): the table's
  randomised height offset, computed here from ``table_z`` rather than by the env."""
  dz = np.asarray(state.info["table_z"]) - 0.80
  return np.stack([np.zeros_like(dz), np.zeros_like(dz), dz], axis=1)


def _k_norm(k, env):
  c = env.config.controller
  return 2.0 * (k - c.k_min) / (c.k_max - c.k_min) - 1.0


@pytest.fixture(scope="module")
def lift():
  env = envs_mjx.make("lift")
  return env, jax.jit(jax.vmap(env.reset)), jax.jit(jax.vmap(env.step))


def test_reach_hits_random_targets(lift):
  env, reset, step = lift
  cfg = env.config.primitives
  rng = np.random.default_rng(0)
  hits = []
  for rep in range(2):  # 64 targets in two batches of the shared batch size
    state = reset(jax.random.split(jax.random.PRNGKey(100 + rep), N))
    lo, hi = np.array(cfg.xyz_bounds[0]), np.array(cfg.xyz_bounds[1])
    lo[2] = 0.86  # above the table (its top is at 0.78-0.82 m) and the cube
    hi[2] = 1.06  # below the top bound (1.10) in every env's table frame
    targets = rng.uniform(lo, hi, size=(N, 3))
    params = _norm(targets - _origin(state), cfg.xyz_bounds)
    state = step(state, _action(env, "reach", params, _k_norm(150.0, env)))
    ee = np.asarray(state.data.site_xpos[:, env._site])
    dist = np.linalg.norm(ee - targets, axis=1)
    assert np.all(np.asarray(state.info["prim"].prim_id) == REACH)
    assert np.all(np.asarray(state.info["prim"].calls) <= 15)
    hits.append(dist < 0.02 + 1e-3)
  rate = np.mean(np.concatenate(hits))
  assert rate >= 0.95, f"reach hit rate {rate:.2f}"


def _grasp_then_reach(lift, reach_z, stages=None):
  """A scripted grasp of the cube, then one reach straight up to ``reach_z(table_z)``; given a
  list ``stages``, appends the env's `task_stages` after each of the two calls."""
  env, reset, step = lift
  cfg = env.config.primitives
  state = reset(jax.random.split(jax.random.PRNGKey(7), N))
  cube = np.asarray(state.data.xpos[:, env._cube_body])
  quat = np.asarray(state.data.xquat[:, env._cube_body])
  yaw = 2 * np.arctan2(quat[:, 3], quat[:, 0])
  grasp_yaw = (yaw + np.pi / 4) % (np.pi / 2) - np.pi / 4  # a cube is symmetric under 90 deg
  origin = _origin(state)
  params = np.concatenate(
    [_norm(cube - origin, cfg.grasp_push_xyz_bounds), (grasp_yaw / cfg.yaw_range)[:, None]],
    axis=1,
  )
  state = step(state, _action(env, "grasp", params, _k_norm(150.0, env)))
  assert np.all(np.asarray(state.info["prim"].prim_id) == GRASP)
  if stages is not None:
    stages.append(jax.device_get(jax.vmap(env.task_stages)(state)))
  target = cube.copy()
  target[:, 2] = reach_z(np.asarray(state.info["table_z"]))
  params = _norm(target - origin, cfg.xyz_bounds)
  state = step(state, _action(env, "reach", params, _k_norm(150.0, env)))
  lifted = np.asarray(state.data.xpos[:, env._cube_body, 2]) - np.asarray(state.info["table_z"])
  assert np.all(np.asarray(state.metrics["unstable"]) == 0)
  if stages is not None:
    stages.append(jax.device_get(jax.vmap(env.task_stages)(state)))
  return np.asarray(state.metrics["success"]), lifted


def test_one_reach_parameter_is_one_height_above_every_table(lift):
  """In the "table" frame a primitive's position parameter means a place above the table:
  one reach goal for the whole batch ends at one height above each env's randomised table
  (the world frame would put it at one world height, off by the table's spread)."""
  env, reset, step = lift
  cfg = env.config.primitives
  state = reset(jax.random.split(jax.random.PRNGKey(3), N))
  table_z = np.asarray(state.info["table_z"])
  assert np.ptp(table_z) > 0.02  # the batch's tables differ by more than the tolerance below
  goal = np.array([-0.05, 0.05, 0.90])  # in the frame of a table at its nominal 0.80 m
  params = np.tile(_norm(goal, cfg.xyz_bounds), (N, 1))
  state = step(state, _action(env, "reach", params, _k_norm(150.0, env)))
  ee = np.asarray(state.data.site_xpos[:, env._site])
  np.testing.assert_allclose(ee[:, :2], np.tile(goal[:2], (N, 1)), atol=0.02)
  above = ee[:, 2] - table_z
  np.testing.assert_allclose(above, goal[2] - 0.80, atol=0.02)  # the reach's threshold
  print("table_z spread", np.ptp(table_z), "height above table spread", np.ptp(above))
  assert np.ptp(above) < np.ptp(table_z) / 2


def test_scripted_grasp_then_reach_lifts_cube(lift):
  stages = []
  success, lifted = _grasp_then_reach(lift, lambda table_z: np.full_like(table_z, 1.08), stages)
  assert np.mean(success) >= 0.9, f"lift success {np.mean(success):.2f}"
  assert np.mean(lifted >= 0.2 + 0.02) >= 0.9  # still up at the end, not only at one instant
  # The stages `impjax eval` reports: held after the grasp, not yet 4 cm up (MAPLE's success);
  # after the reach, held and 4 cm up exactly where the cube's centre is 2 + 4 cm over the table.
  after_grasp, after_reach = stages
  assert np.mean(after_grasp["grasped"]) >= 0.9 and not after_grasp["lifted_4cm"].any()
  np.testing.assert_array_equal(after_reach["lifted_4cm"], lifted - 0.02 >= 0.04)
  assert np.all(after_reach["grasped"][success > 0.5])


def test_a_reach_to_the_floor_of_lifts_keypoint_box_succeeds(lift):
  """Lift's reach keypoint box lies above the success height, as MAPLE's does for its own
  criterion: a grasp, then one reach to the box's lowest point (no affordance penalty there),
  lifts the cube to success. (At the earlier keypoint, table + 0.20 m with a +-0.10 m box, a
  reach aimed at the keypoint itself ended short: a grasped cube's centre needs table + 0.22.)"""
  env, reset, _ = lift
  first = jax.tree.map(lambda x: x[0], reset(jax.random.split(jax.random.PRNGKey(7), N)))
  points, _, tau = env.keypoints(first.data, first.info)
  # The reach row's keypoint minus its z half-width, above the table: what the env returns.
  floor = float(points[2, 0, 2] - tau[2, 2] - first.info["table_z"])
  success, _ = _grasp_then_reach(lift, lambda table_z: table_z + floor)
  assert np.mean(success) >= 0.9, f"lift success {np.mean(success):.2f} at table + {floor:.2f}"


# Compliance -> lower force pushing into a table is test_tasks' Wipe check (K_z 10 against
# 300 in the shared Wipe batch). A Lift twin here built an env of its own (fixed table, no
# adaptation, a grasp range below the table) for 100 s of CI, and checked the same law.


def test_lift_success_pays_clearly_more_per_call_than_any_shaped_state():
  """Per call (x5 reward scale) success must beat the best non-success state by MAPLE's ~2.2."""
  from envs_mjx import lift as lift_task

  scale = envs_mjx.default_config("lift").reward_scale
  lifts = np.linspace(0.0, lift_task.LIFT_SUCCESS - 1e-4, 200)
  best_shaped = max(
    float(lift_task.lift_reward(d, g, h)) * scale
    for d in (0.0, 0.01)
    for g in (0.0, 1.0)
    for h in lifts
  )
  success = float(lift_task.lift_reward(0.0, 1.0, lift_task.LIFT_SUCCESS)) * scale
  assert success == pytest.approx(scale)
  assert success - best_shaped >= 2.2
  # Height still shapes while grasped below the success height.
  assert float(lift_task.lift_reward(0.0, 1.0, 0.15)) > float(lift_task.lift_reward(0.0, 1.0, 0.0))


def test_observation_has_no_time_input(lift):
  """Bootstrapping runs through episode ends, so the obs must not depend on the step count."""
  env, reset, _ = lift
  state = jax.tree.map(lambda x: x[0], reset(jax.random.split(jax.random.PRNGKey(3), 2)))
  obs = jax.jit(env._obs)
  early = obs(state.data, state.info)
  late = obs(state.data, {**state.info, "steps": jnp.int32(env.config.horizon - 1)})
  np.testing.assert_array_equal(np.asarray(early), np.asarray(late))

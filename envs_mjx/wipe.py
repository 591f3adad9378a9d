"""Wipe: stains on the table, wiped off by a pad pressed onto them (the paper's appendix).

Stains: ``NUM_MARKERS`` markers along one random connected path (robosuite's WipeArena: 5 mm
steps, direction drifting and turned back at the region's edge), line width 4 cm, inside a
region of 40 % of the (MAPLE-sized, 0.5 x 0.8 m) wipe table's half extents ("coverage"),
centred 0.46 m in front of the robot base as in MAPLE. The markers are env state (positions and
an alive mask in ``info``), not geoms, so the only contacts are tool-table.

A marker is wiped when the tool (a square sponge pad) touches the table (a tool-table contact
within ``CONTACT_DIST``: the contact force chatters between substeps, the contact does not) and
the marker's centre lies inside the tool's footprint (the pad's inscribed disc, radius 4 cm).
It is checked every control step against the footprint swept since the previous control step
(when the tool was in contact at both ends), so fast strokes do not skip markers.

Success: no marker left. Shaping and the per-primitive force term as MAPLE's Wipe
(``reference/maple_robosuite.md`` §1.6), normalised by 1.5.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from mujoco import mjx

from envs_mjx import physics
from envs_mjx.base import PandaPrimitiveEnv, TaskConfig
from impjax.primitives import PrimitiveConfig

NUM_MARKERS = 150  # MAPLE
LINE_WIDTH = 0.04
COVERAGE = 0.40  # the paper's table coverage (robosuite's coverage_factor)
WIPE_TABLE_HALF = (0.25, 0.40)  # MAPLE's wipe table (0.5 x 0.8 m)
STAIN_CENTER = (-0.10, 0.0)  # MAPLE's table centre relative to the robot base, in this scene
PATH_STEP = 0.005  # m between markers (robosuite)
CONTACT_DIST = 1e-3  # m: tool-table contact (MuJoCo's contact distance, < 0 when penetrating)
FORCE_LIMIT = 60.0  # N: MAPLE's per-primitive force penalty threshold
# MAPLE's Wipe table is slippery: friction (0.03, 0.005, 1e-4), the tool's 0.001 (robosuite
# DEFAULT_WIPE_CONFIG); MuJoCo takes the larger, so the table's randomised value rules.
TABLE_FRICTION = (0.02, 0.04)  # around MAPLE's 0.03
AFF_TAU = (0.15, 0.25, 0.03)


def default_config() -> TaskConfig:
  return TaskConfig(
    skills=("atomic", "reach", "push"),
    horizon=300,
    table_friction=TABLE_FRICTION,
    # MAPLE's Wipe bounds [[-.10,-.30,.75],[.20,.30,1.00]] (push z .80-.85) relative to its base,
    # moved to this scene's base; push z down to 0.75 so it can press on a lowered table.
    primitives=PrimitiveConfig(
      xyz_bounds=((-0.25, -0.30, 0.75), (0.05, 0.30, 1.00)),
      grasp_push_xyz_bounds=((-0.25, -0.30, 0.75), (0.05, 0.30, 0.85)),
      position_limits=((-0.30, -0.35, 0.75), (0.10, 0.35, 1.15)),
    ),
  )


def stain_path(rng: jax.Array, table_z: jax.Array) -> jax.Array:
  """(NUM_MARKERS, 3) marker centres on one connected random path on the table top."""
  center = jnp.asarray(STAIN_CENTER)
  lim = COVERAGE * jnp.asarray(WIPE_TABLE_HALF) - LINE_WIDTH / 2
  k_start, k_dir, k_turn, k_angle = jax.random.split(rng, 4)
  start = center + jax.random.uniform(k_start, (2,), minval=-lim, maxval=lim)
  direction = jax.random.uniform(k_dir, (), minval=0.0, maxval=2 * jnp.pi)
  turns = jax.random.uniform(k_turn, (NUM_MARKERS,)) > 0.7
  angles = 0.5 * jax.random.normal(k_angle, (NUM_MARKERS,))

  def body(carry, x):
    pos, d = carry
    turn, angle = x
    d = d + jnp.where(turn, angle, 0.0)
    cand = pos + PATH_STEP * jnp.array([jnp.sin(d), jnp.cos(d)])
    # robosuite resamples the direction until the step stays inside; reflecting is the same
    # idea without a while loop.
    off = jnp.abs(cand - center) > lim
    d = jnp.where(off[0], -d, d)
    d = jnp.where(off[1], jnp.pi - d, d)
    new = pos + PATH_STEP * jnp.array([jnp.sin(d), jnp.cos(d)])
    new = jnp.clip(new, center - lim, center + lim)
    return (new, d), pos

  _, xy = jax.lax.scan(body, (start, direction), (turns, angles))
  return jnp.concatenate([xy, jnp.full((NUM_MARKERS, 1), table_z)], axis=1)


def _segment_distance(p: jax.Array, a: jax.Array, b: jax.Array) -> jax.Array:
  """Distance of points ``p`` (N, 2) from the segment a-b."""
  ab = b - a
  t = jnp.clip(jnp.dot(p - a, ab) / jnp.maximum(jnp.dot(ab, ab), 1e-9), 0.0, 1.0)
  return jnp.linalg.norm(p - (a + t[:, None] * ab), axis=-1)


class WipeEnv(PandaPrimitiveEnv):
  xml_name = "wipe.xml"
  force_geom_names = ("table_top",)
  robot_geom_names = ("wipe_tool",)
  reward_uses_sampled_force = True  # the force term of the reward (MAPLE's sensor)

  def _post_init(self) -> None:
    # The footprint: the square pad's inscribed disc (yaw-free, and exact to sweep).
    self.tool_radius = float(min(self._mj_model.geom("wipe_tool").size[:2]))

  def _reset_task(self, rng, qpos, table_z):
    markers = stain_path(rng, table_z)
    return qpos, {
      "markers": markers,
      "alive": jnp.ones(NUM_MARKERS, jnp.float32),
      "tool_prev": jnp.zeros(3),
      "contact_prev": jnp.zeros(()),
    }

  # ---- stains ---------------------------------------------------------------------------------
  def tool_force(self, data: mjx.Data) -> jax.Array:
    """Tool-table normal force (N) at this instant."""
    return self.interaction_force(data)

  def tool_contact(self, data: mjx.Data) -> jax.Array:
    """1.0 when the tool touches the table top."""
    mask = physics.pair_mask(data, self._robot_geoms, self._force_geoms)
    dist = jnp.where(mask, physics.contact_dist(data), jnp.inf)
    return (jnp.min(dist) < CONTACT_DIST).astype(jnp.float32)

  def wipe_markers(self, data: mjx.Data, info: dict) -> tuple[jax.Array, jax.Array]:
    """(new alive mask, contact flag) after this control step."""
    tool, _ = self.ee_pose(data)
    contact = self.tool_contact(data)
    start = jnp.where(info["contact_prev"] > 0, info["tool_prev"][:2], tool[:2])
    dist = _segment_distance(info["markers"][:, :2], start, tool[:2])
    wiped = (contact > 0) & (dist < self.tool_radius)
    return jnp.where(wiped, 0.0, info["alive"]), contact

  def stain_stats(self, info: dict) -> tuple[jax.Array, jax.Array, jax.Array]:
    """(fraction wiped, centroid (3,) of the markers left, radius of the markers left)."""
    alive, markers = info["alive"], info["markers"]
    n_alive = jnp.sum(alive)
    # With nothing left the centroid falls back to all markers' (any point would do).
    w = jnp.where(n_alive > 0, alive, jnp.ones_like(alive))
    centroid = jnp.sum(markers * w[:, None], 0) / jnp.sum(w)
    radius = jnp.max(jnp.where(w > 0, jnp.linalg.norm(markers[:, :2] - centroid[:2], axis=-1), 0.0))
    return 1.0 - n_alive / NUM_MARKERS, centroid, radius

  # ---- task -----------------------------------------------------------------------------------
  def nearest_marker(self, ee: jax.Array, info: dict) -> jax.Array:
    """The vector (3,) from ``ee`` to the nearest marker left (in xy); zeros with none left."""
    d = jnp.linalg.norm(info["markers"][:, :2] - ee[:2], axis=-1)
    i = jnp.argmin(jnp.where(info["alive"] > 0, d, jnp.inf))
    return jnp.where(jnp.sum(info["alive"]) > 0, info["markers"][i] - ee, 0.0)

  def _task_obs(self, data, info):
    ee, _ = self.ee_pose(data)
    frac, centroid, radius = self.stain_stats(info)
    to_centroid = centroid - ee
    parts = [
      jnp.stack([frac, radius]),
      centroid,
      to_centroid,
      jnp.stack([jnp.linalg.norm(to_centroid), info["contact_prev"]]),
      jnp.atleast_1d(self.tool_force(data) / 100.0),
    ]
    if self.config.stain_nearest_obs:
      parts.append(self.nearest_marker(ee, info))
    return jnp.concatenate(parts)

  def _task_reward(self, data, info):
    alive, contact = self.wipe_markers(data, info)
    ee, _ = self.ee_pose(data)
    new = {"alive": alive, "tool_prev": ee, "contact_prev": contact}
    frac, centroid, radius = self.stain_stats({**info, **new})
    success = (jnp.sum(alive) == 0).astype(jnp.float32)
    gap = jnp.maximum(jnp.linalg.norm(ee[:2] - centroid[:2]) - radius, 0.0) + jnp.maximum(
      ee[2] - (info["table_z"] + 0.01), 0.0
    )
    shaped = frac + 0.05 * (1.0 - jnp.tanh(5.0 * gap)) + 0.05 * contact
    shaped = jnp.where(success > 0, 1.5, shaped)
    # MAPLE's force term on the maximum since the primitive started of the force sampled once
    # per control step, as robosuite's sensor is (not the substep maximum: touch-down spikes
    # between samples would cost a pressed stroke as much as the whole wipe reward).
    f = info["prim_sampled_force"]
    force_term = jnp.where(
      f > FORCE_LIMIT, -0.01 * f, jnp.where((f > 0.5) & (contact > 0), 0.001 * f, 0.0)
    )
    return (shaped + force_term) / 1.5, success, new

  def task_stages(self, state):
    frac, _, _ = self.stain_stats(state.info)
    return {
      "table_contact": self.tool_contact(state.data) > 0.5,
      "wiped_half": frac >= 0.5,
      "wiped_90pct": frac >= 0.9,
      "wiped_97pct": frac >= 0.97,  # 4 markers or fewer left: a near miss
    }

  def keypoints(self, data, info):
    # MAPLE Wipe: reach and push at the centroid of the markers left, tau [.15, .25, .03].
    _, centroid, radius = self.stain_stats(info)
    points = jnp.broadcast_to(centroid, (7, 1, 3))
    mask = jnp.zeros((7, 1), bool).at[2, 0].set(True).at[4, 0].set(True)
    tau = jnp.asarray(AFF_TAU)
    if self.config.stain_tau:  # no wider than the stain left plus the pad's footprint
      tau = tau.at[:2].set(jnp.minimum(tau[:2], radius + self.tool_radius))
    return points, mask, jnp.broadcast_to(tau, (7, 3))


def make(config: TaskConfig) -> WipeEnv:
  return WipeEnv(config)


__all__ = ["WipeEnv", "default_config", "make", "stain_path"]

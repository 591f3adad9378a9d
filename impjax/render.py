"""``impjax render``: render the first world of a batched rollout to MP4 (or PNG, GIF).

    impjax render --task wipe --scripted --out rollout.mp4
    impjax render --policy RUN_DIR --out rollout.mp4
    impjax render --task door --out door.png          # one frame (the last one)

The batch runs with ``jit(vmap(env.control_step))``; every control step, world 0 is copied into
a MuJoCo C ``MjData`` (with world 0's randomised model: table height, object/door poses) and drawn
offscreen with ``mujoco.Renderer``, so frames come at the control rate (10 Hz by default). Wipe's
stain markers are not geoms; they are drawn as extra scene discs.
Offscreen OpenGL: ``MUJOCO_GL`` is used when set; otherwise EGL, then OSMesa, are tried (see
docs/tasks.md for the system packages).
"""

from __future__ import annotations

import argparse
import os
import sys
import warnings

import numpy as np

from impjax.validation import FINITE, POSITIVE, POSITIVE_INT, SEED, Kind, is_int
from impjax.validation import check_args as check_args_

DEFAULT_CAMERA = {
  "lookat": (-0.05, 0.0, 0.88),
  "distance": 1.55,
  "azimuth": 40.0,
  "elevation": -28.0,
}
FAST_COMPILE = {"xla_backend_optimization_level": 0}
# Fields that ``env.randomized_model`` may change per env and that rendering needs.
_MODEL_FIELDS = ("body_pos", "body_quat", "geom_pos", "geom_quat", "geom_size", "site_pos")


def ensure_gl_backend() -> str:
  """Makes ``mujoco.Renderer`` work headless; returns the backend in use.

  ``import mujoco`` picks its OpenGL backend from ``MUJOCO_GL`` once, at import time (GLFW when
  unset, which needs a display). When unset, this swaps in EGL, falling back to OSMesa.
  """
  chosen = os.environ.get("MUJOCO_GL", "").strip().lower()
  if chosen:
    return chosen
  from mujoco.rendering.classic import gl_context

  errors = []
  for backend in ("egl", "osmesa"):
    try:
      if backend == "egl":
        from mujoco.egl import GLContext
      else:
        os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")
        from mujoco.osmesa import GLContext
      ctx = GLContext(8, 8)
      ctx.free()
    except Exception as e:  # noqa: BLE001  (any failure means: try the next backend)
      errors.append(f"{backend}: {e}")
      continue
    os.environ["MUJOCO_GL"] = backend
    gl_context.GLContext = GLContext
    return backend
  raise RuntimeError(
    "no headless OpenGL backend works (" + "; ".join(errors) + "); install libegl1 + "
    "libgl1-mesa-dri (EGL) or libosmesa6 (OSMesa), or set MUJOCO_GL"
  )


class FrameRenderer:
  """Draws world ``world`` of a batched (or a single) env state as an RGB array."""

  def __init__(self, env, width: int = 640, height: int = 480, camera: dict | None = None):
    import mujoco

    ensure_gl_backend()
    self.env = env
    self.model = _copy_model(env.mj_model)
    self.model.vis.global_.offwidth = max(self.model.vis.global_.offwidth, width)
    self.model.vis.global_.offheight = max(self.model.vis.global_.offheight, height)
    self.data = mujoco.MjData(self.model)
    self.renderer = mujoco.Renderer(self.model, height, width)
    cam = mujoco.MjvCamera()
    spec = {**DEFAULT_CAMERA, **(camera or {})}
    cam.lookat[:] = spec["lookat"]
    cam.distance, cam.azimuth, cam.elevation = spec["distance"], spec["azimuth"], spec["elevation"]
    self.camera = cam
    # Group 3 holds the collision geoms (hand, finger pads, tool): draw them, the hand has no
    # other visual.
    self.option = mujoco.MjvOption()
    self.option.geomgroup[3] = 1

  def frame(self, state, world: int | None = 0) -> np.ndarray:
    """(H, W, 3) uint8 image; ``world=None`` for an unbatched state."""
    import jax
    import mujoco

    pick = (lambda x: x) if world is None else (lambda x: x[world])
    info = jax.tree.map(pick, state.info)
    m = jax.device_get(self.env.randomized_model(info))
    for name in _MODEL_FIELDS:
      getattr(self.model, name)[:] = np.asarray(getattr(m, name))
    d = jax.device_get(jax.tree.map(pick, state.data))
    self.data.qpos[:] = np.asarray(d.qpos)
    self.data.qvel[:] = np.asarray(d.qvel)
    if self.model.nmocap:
      self.data.mocap_pos[:] = np.asarray(d.mocap_pos)
      self.data.mocap_quat[:] = np.asarray(d.mocap_quat)
    mujoco.mj_forward(self.model, self.data)
    self.renderer.update_scene(self.data, self.camera, self.option)
    if "markers" in info:
      _draw_markers(self.renderer.scene, np.asarray(info["markers"]), np.asarray(info["alive"]))
    return self.renderer.render().copy()

  def close(self) -> None:
    self.renderer.close()


def _copy_model(model):
  import copy

  return copy.deepcopy(model)  # the per-world fields are written into this copy


def _draw_markers(scene, markers: np.ndarray, alive: np.ndarray, radius: float = 0.02) -> None:
  """Wipe's stains: a thin dark disc per marker left."""
  import mujoco

  for pos in markers[alive > 0]:
    if scene.ngeom >= scene.maxgeom:
      return
    mujoco.mjv_initGeom(
      scene.geoms[scene.ngeom],
      mujoco.mjtGeom.mjGEOM_CYLINDER,
      np.array([radius, radius, 0.0008]),
      np.asarray(pos, np.float64) + np.array([0.0, 0.0, 0.0009]),
      np.eye(3).flatten(),
      np.array([0.25, 0.18, 0.1, 1.0], np.float32),
    )
    scene.ngeom += 1


def write_frames(path: str, frames: list[np.ndarray], fps: float) -> str:
  """PNG: the last frame; MP4 via imageio-ffmpeg (GIF via Pillow when that is missing)."""
  from PIL import Image

  os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
  ext = os.path.splitext(path)[1].lower()
  if ext == ".png":
    Image.fromarray(frames[-1]).save(path)
    return path
  if ext == ".gif":
    imgs = [Image.fromarray(f) for f in frames]
    imgs[0].save(path, save_all=True, append_images=imgs[1:], duration=int(1000 / fps), loop=0)
    return path
  try:
    import imageio.v2 as imageio

    with warnings.catch_warnings():
      # imageio-ffmpeg starts ffmpeg with fork+exec, which is safe here.
      warnings.filterwarnings("ignore", message=r"os\.fork\(\) was called")
      imageio.mimwrite(path, frames, fps=fps, macro_block_size=1)
    return path
  except (ImportError, ValueError, RuntimeError) as e:
    gif = os.path.splitext(path)[0] + ".gif"
    print(f"impjax render: no MP4 writer ({e}); writing {gif}", file=sys.stderr)
    return write_frames(gif, frames, fps)


def _policy(args, env):
  """(env, policy(states, needs) -> actions) for the chosen source."""
  import jax

  from impjax import scripted

  if args.policy:
    try:
      from impjax.checkpoint import load_policy
    except ImportError:
      raise SystemExit("impjax render: policy loading not available") from None
    env, policy_fn, _ = load_policy(args.policy)
    act = jax.jit(policy_fn)
    key = [jax.random.PRNGKey(args.seed + 1)]

    def learned(states, needs):
      key[0], k = jax.random.split(key[0])
      return np.asarray(act(states.obs, k)[0])

    return env, learned
  if args.scripted:
    if args.task not in scripted.SCRIPTS:
      raise SystemExit(f"impjax render: no scripted solution for {args.task!r}")
    return env, scripted.ScriptPolicy(env, scripted.SCRIPTS[args.task](env))
  return env, scripted.random_policy(env, np.random.default_rng(args.seed))


def add_arguments(p: argparse.ArgumentParser) -> None:
  p.add_argument("--task", default="lift", help="task name (ignored with --policy)")
  p.add_argument("--policy", metavar="RUN_DIR", default=None, help="a run folder's policy")
  p.add_argument("--scripted", action="store_true", help="the task's scripted solution")
  p.add_argument("--out", default="rollout.mp4", help=".mp4, .gif or .png (one frame)")
  p.add_argument("--num-envs", type=int, default=1, help="batch size (world 0 is drawn)")
  p.add_argument("--seed", type=int, default=0)
  p.add_argument("--steps", type=int, default=None, help="control steps (default: horizon)")
  p.add_argument("--width", type=int, default=640)
  p.add_argument("--height", type=int, default=480)
  p.add_argument("--azimuth", type=float, default=DEFAULT_CAMERA["azimuth"])
  p.add_argument("--elevation", type=float, default=DEFAULT_CAMERA["elevation"])
  p.add_argument("--distance", type=float, default=DEFAULT_CAMERA["distance"])


FRAME_SIZE = Kind(
  "frame_size", "an integer in [1, 8192] (pixels)", lambda x: is_int(x) and 0 < x <= 8192
)
# What each flag allows; flags in UNSET are None when not given.
RUN_CHECKS: dict[str, Kind] = {
  "num_envs": POSITIVE_INT,
  "seed": SEED,
  "steps": POSITIVE_INT,
  "width": FRAME_SIZE,
  "height": FRAME_SIZE,
  "azimuth": FINITE,
  "elevation": FINITE,
  "distance": POSITIVE,
}
UNSET = ("steps",)
FORMATS = (".mp4", ".gif", ".png")


def check_args(args: argparse.Namespace) -> None:
  """Every flag and the policy's run folder, before GL, an env or JAX start (ValueError)."""
  from impjax import checkpoint

  if args.policy and args.scripted:
    raise ValueError("choose --policy or --scripted, not both")
  check_args_(args, RUN_CHECKS, skip_none=UNSET)
  if os.path.splitext(args.out)[1].lower() not in FORMATS:
    raise ValueError(f"--out {args.out!r} must end in {', '.join(FORMATS)}")
  if args.policy:
    checkpoint.check_run(args.policy)
  else:
    import envs_mjx

    envs_mjx.default_config(args.task)  # an unknown task lists the valid ones


def run(args: argparse.Namespace) -> int:
  try:
    check_args(args)
  except (FileNotFoundError, ValueError) as e:
    print(f"impjax render: error: {e}", file=sys.stderr)
    return 2
  backend = ensure_gl_backend()
  import jax

  import envs_mjx
  from impjax import scripted

  env = None if args.policy else envs_mjx.make(args.task)
  try:
    env, policy = _policy(args, env)
  except FileNotFoundError as e:
    print(f"impjax render: error: {e}", file=sys.stderr)
    return 2
  camera = {"azimuth": args.azimuth, "elevation": args.elevation, "distance": args.distance}
  renderer = FrameRenderer(env, args.width, args.height, camera)
  keys = jax.random.split(jax.random.PRNGKey(args.seed), args.num_envs)
  # Reset runs once: compile it fast (XLA -O0 compiles ~4x faster on CPU).
  reset = jax.jit(jax.vmap(env.reset)).lower(keys).compile(FAST_COMPILE)
  states = reset(keys)
  frames = [renderer.frame(states)]
  single = os.path.splitext(args.out)[1].lower() == ".png" and args.steps is None
  if not single or args.policy or args.scripted:
    states = scripted.rollout_control(
      env,
      states,
      policy,
      max_steps=args.steps or env.config.horizon,
      on_step=lambda s: frames.append(renderer.frame(s)),
    )
  path = write_frames(args.out, frames, fps=1.0 / env.dt)
  succ = float(np.asarray(states.metrics["success"])[0])
  print(f"impjax render: {len(frames)} frames ({backend}) -> {path}; world 0 success {succ:.0f}")
  renderer.close()
  return 0


def main(argv: list[str] | None = None) -> int:
  parser = argparse.ArgumentParser(prog="impjax render", description=__doc__.splitlines()[0])
  add_arguments(parser)
  return run(parser.parse_args(argv))


__all__ = ["FrameRenderer", "add_arguments", "ensure_gl_backend", "run", "write_frames"]


if __name__ == "__main__":
  sys.exit(main())

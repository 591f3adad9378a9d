"""Offscreen rendering: a non-blank frame of a reset state, the writers and the CLI wiring."""

from __future__ import annotations

import argparse
import functools

import jax
import numpy as np
import pytest

import envs_mjx
from impjax import render


@functools.cache
def _reset_state(task: str):
  env = envs_mjx.make(task)
  key = jax.random.PRNGKey(3)
  reset = jax.jit(env.reset).lower(key).compile(render.FAST_COMPILE)
  return env, reset(key)


@pytest.fixture(scope="module")
def wipe_frames():
  """(frame, the same frame with every stain wiped)."""
  try:
    render.ensure_gl_backend()
  except RuntimeError as e:
    pytest.skip(f"no offscreen OpenGL here: {e}")
  env, state = _reset_state("wipe")
  r = render.FrameRenderer(env, width=160, height=120)
  frame = r.frame(state, world=None)
  clean = state.replace(info={**state.info, "alive": 0.0 * state.info["alive"]})
  clean_frame = r.frame(clean, world=None)
  r.close()
  return frame, clean_frame


def test_frame_is_not_blank(wipe_frames):
  frame, clean = wipe_frames
  assert frame.shape == (120, 160, 3) and frame.dtype == np.uint8
  assert frame.astype(np.float32).std() > 10.0
  # The stain markers are drawn (they are not geoms, the renderer adds them).
  assert np.abs(frame.astype(int) - clean.astype(int)).sum(-1).astype(bool).sum() > 20


def test_writers(tmp_path, wipe_frames):
  frames = [wipe_frames[0], wipe_frames[1]]
  png = render.write_frames(str(tmp_path / "f.png"), frames, fps=10)
  gif = render.write_frames(str(tmp_path / "f.gif"), frames, fps=10)
  mp4 = render.write_frames(str(tmp_path / "f.mp4"), frames, fps=10)
  from PIL import Image

  assert np.array_equal(np.asarray(Image.open(png).convert("RGB")), frames[-1])
  for path in (gif, mp4):
    assert (tmp_path / path).stat().st_size > 0


def test_cli_arguments():
  p = argparse.ArgumentParser()
  render.add_arguments(p)
  args = p.parse_args(["--task", "door", "--scripted", "--out", "x.png"])
  assert args.task == "door" and args.scripted and args.out == "x.png"

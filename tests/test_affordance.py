"""Affordances at hand-computed points, under vmap, and the coupling heatmap."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from experiments import affordance_heatmap
from impjax import affordance

K_MIN, K_MAX = 10.0, 300.0
ORIGIN = jnp.zeros((1, 3))
ONE = jnp.ones((1,), dtype=bool)


def _pos(point, keypoints=ORIGIN, mask=ONE, tau=0.03, scale=10.0):
  return float(affordance.position_affordance(jnp.asarray(point), keypoints, mask, tau, scale))


def test_inside_box_is_one():
  assert _pos([0.01, -0.02, 0.03]) == 1.0  # on the box face counts as inside
  assert _pos([0.05, 0.0, 0.0], tau=jnp.array([0.06, 0.01, 0.01])) == 1.0


def test_l1_excess_outside_box():
  # |d| - tau per axis: 0.07, 0.02, 0 -> L1 excess 0.09.
  assert _pos([0.1, -0.05, 0.0]) == pytest.approx(1.0 - math.tanh(10 * 0.09), abs=1e-6)
  # Per-axis tau: excess (0.1-0.12)+ + (0.05-0.01) + (0.04-0.04) = 0.04.
  tau = jnp.array([0.12, 0.01, 0.04])
  assert _pos([0.1, 0.05, 0.04], tau=tau) == pytest.approx(1 - math.tanh(0.4), abs=1e-6)
  # The scale enters as tanh(scale * excess).
  assert _pos([0.13, 0.0, 0.0], scale=2.0) == pytest.approx(1 - math.tanh(0.2), abs=1e-6)


def test_nearest_keypoint_counts_and_masked_are_ignored():
  keypoints = jnp.array([[0.0, 0.0, 0.0], [0.5, 0.0, 0.0], [0.2, 0.0, 0.0]])
  point = [0.2, 0.0, 0.0]
  assert _pos(point, keypoints, jnp.array([True, True, True])) == 1.0
  # Masking the coincident keypoint leaves the origin, excess 0.2 - 0.03 = 0.17.
  masked = _pos(point, keypoints, jnp.array([True, False, False]))
  assert masked == pytest.approx(1 - math.tanh(1.7), abs=1e-6)


def test_no_valid_keypoint_is_zero():
  assert _pos([0.0, 0.0, 0.0], mask=jnp.zeros((1,), dtype=bool)) == 0.0


def test_stiffness_affordance():
  sa = lambda k, scale=1.0: float(
    affordance.stiffness_affordance(jnp.asarray(k, jnp.float32), K_MIN, K_MAX, scale)
  )
  assert sa([K_MIN] * 3) == pytest.approx(1.0)
  assert sa([K_MAX] * 3) == pytest.approx(1 - math.tanh(1.0), abs=1e-6)
  # Axes averaged: k_hat = (0 + 1 + 0.5) / 3 = 0.5.
  assert sa([10.0, 300.0, 155.0]) == pytest.approx(1 - math.tanh(0.5), abs=1e-6)
  assert sa([155.0] * 4, scale=2.0) == pytest.approx(1 - math.tanh(1.0), abs=1e-6)


def test_coupling_formula():
  c = lambda p, k, w=0.1: float(affordance.coupled_affordance(jnp.float32(p), jnp.float32(k), w))
  assert affordance.COUPLING_WEIGHT == 0.3  # the default (docs/design.md)
  assert c(1.0, 1.0) == pytest.approx(1.1)  # placed and compliant: a bonus of w
  assert c(1.0, 0.0) == pytest.approx(1.0)  # placed but stiff: exactly MAPLE's
  assert c(0.5, 0.0) == pytest.approx(0.5)
  assert c(0.0, 1.0) == 0.0  # far away: compliance earns nothing
  assert c(0.8, 0.3, w=0.2) == pytest.approx(0.8 * (1.0 + 0.2 * 0.3))


def test_coupling_meets_the_spec_requirements():
  """(a) position rules far away, (b) placement never worse off than MAPLE, (c) compliance
  scores higher inside the box, at the default weight, over a grid of a_pos and stiffness."""
  a_pos = jnp.linspace(0.0, 1.0, 21)[:, None]
  k = jnp.linspace(K_MIN, K_MAX, 11)
  a_k = jax.vmap(lambda s: affordance.stiffness_affordance(jnp.full((4,), s), K_MIN, K_MAX))(k)
  a = affordance.coupled_affordance(a_pos, a_k[None, :])
  penalty = affordance.affordance_penalty(a)
  maple = affordance.affordance_penalty(a_pos)
  assert np.all(penalty >= maple - 1e-6)  # (b): never below MAPLE's reward
  assert np.all(np.asarray(penalty[-1]) >= 0.0)  # inside the box: no penalty at any K
  assert np.all(np.diff(np.asarray(a[-1])) < 0)  # (c): stiffer scores lower in the box
  # (a): with the position affordance at 0.1, stiffness moves the penalty by
  # 15 w a_pos tanh(1) = 0.34 at w = 0.3: under 3 % of MAPLE's 15, against 13.5 of position.
  spread = float(penalty[2].max() - penalty[2].min())
  assert spread == pytest.approx(15 * 0.3 * 0.1 * math.tanh(1.0), rel=1e-4) and spread < 0.45


def test_unscored_coupling_formula():
  u = lambda k, w=0.1: float(affordance.unscored_coupled_affordance(jnp.float32(k), w))
  assert u(1.0) == pytest.approx(1.0)  # compliant: MAPLE's 1, no bonus to farm
  assert u(1 - math.tanh(1.0)) == pytest.approx(1 - 0.1 * math.tanh(1.0))  # at k_max
  assert u(0.5, w=0.3) == pytest.approx(0.85)
  # The stiffness spread equals the scored primitives' bonus spread (same gradient in K).
  spread = u(1.0) - u(0.2)
  bonus = float(
    affordance.coupled_affordance(1.0, 1.0, 0.1) - affordance.coupled_affordance(1.0, 0.2, 0.1)
  )
  assert spread == pytest.approx(bonus)


def test_taxed_coupling_formula():
  """``coupling_tax``: a placed call scores a_pos (1 - w (1 - a_K)), never above MAPLE's a_pos,
  so at a_pos = 1 it scores exactly as an unscored call at the same stiffness."""
  t = lambda p, k, w=0.3: float(affordance.taxed_affordance(jnp.float32(p), jnp.float32(k), w))
  assert t(1.0, 1.0) == pytest.approx(1.0)  # placed and compliant: MAPLE's, no bonus
  assert t(1.0, 1 - math.tanh(1.0)) == pytest.approx(1 - 0.3 * math.tanh(1.0))  # at K_max
  assert t(0.5, 0.5) == pytest.approx(0.5 * 0.85)
  assert t(0.0, 1.0) == 0.0
  for k in (0.2, 0.6, 1.0):
    assert t(1.0, k) == pytest.approx(float(affordance.unscored_coupled_affordance(k, 0.3)))
  # (c) holds: stiffer scores lower inside the box; the most it costs over MAPLE is 15 w tanh 1.
  penalty = lambda k: float(affordance.affordance_penalty(affordance.taxed_affordance(1.0, k)))
  assert penalty(1.0) > penalty(0.5) > penalty(1 - math.tanh(1.0))
  assert penalty(1 - math.tanh(1.0)) == pytest.approx(-15 * 0.3 * math.tanh(1.0), rel=1e-5)


def test_penalty():
  assert float(affordance.affordance_penalty(jnp.float32(0.25))) == pytest.approx(-11.25)


def test_batched_under_vmap():
  points = jnp.array([[0.01, 0.0, 0.0], [0.1, -0.05, 0.0], [0.0, 0.0, 0.0]])
  keypoints = jnp.broadcast_to(ORIGIN, (3, 1, 3))
  masks = jnp.array([[True], [True], [False]])
  stiff = jnp.array([[K_MIN] * 3, [K_MAX] * 3, [155.0] * 3])

  def one(p, kp, m, k):
    a_pos = affordance.position_affordance(p, kp, m, 0.03, 10.0)
    a_k = affordance.stiffness_affordance(k, K_MIN, K_MAX)
    return a_pos, a_k, affordance.coupled_affordance(a_pos, a_k)

  a_pos, a_k, a = jax.jit(jax.vmap(one))(points, keypoints, masks, stiff)
  want_pos = [1.0, 1 - math.tanh(0.9), 0.0]
  want_k = [1.0, 1 - math.tanh(1.0), 1 - math.tanh(0.5)]
  np.testing.assert_allclose(a_pos, want_pos, atol=1e-6)
  np.testing.assert_allclose(a_k, want_k, atol=1e-6)
  want = [p * (1.0 + 0.3 * k) for p, k in zip(want_pos, want_k)]  # the default w
  np.testing.assert_allclose(a, want, atol=1e-6)


def test_heatmap_grid_values():
  dist, k_hat, grid = affordance_heatmap.coupling_grid(num=31, tau=0.06)
  assert grid.shape == (31, 31) and dist[-1] == pytest.approx(0.3) and k_hat[-1] == 1.0
  assert grid[0, 0] == pytest.approx(1.3)  # at the keypoint, fully compliant (w = 0.3)
  assert grid[-1, 0] == pytest.approx(1.0 + 0.3 * (1 - math.tanh(1.0)), abs=1e-6)
  # Far edge, distance 0.3: a_pos = 1 - tanh(10 * 0.24); stiffness adds at most 30 % of it.
  a_far = 1 - math.tanh(2.4)
  assert grid[0, -1] == pytest.approx(a_far * 1.3, abs=1e-6)
  assert grid[-1, -1] == pytest.approx(a_far * (1.0 + 0.3 * (1 - math.tanh(1.0))), abs=1e-6)
  assert np.all(np.diff(grid, axis=0) <= 1e-7)  # stiffer never scores higher


def test_heatmap_grid_with_the_tax():
  """``tax_weight``: the placed term a_pos (1 - W (1 - a_K)): MAPLE's a_pos at K_min, 15 W tanh 1
  below it at K_max inside the box (1.14 a call at W = 0.1)."""
  dist, k_hat, grid = affordance_heatmap.coupling_grid(num=31, tau=0.06, tax_weight=0.1)
  assert grid[0, 0] == pytest.approx(1.0)
  assert 15 * (1 - grid[-1, 0]) == pytest.approx(15 * 0.1 * math.tanh(1.0), abs=1e-5)
  a_far = 1 - math.tanh(2.4)
  assert grid[0, -1] == pytest.approx(a_far, abs=1e-6)
  assert np.all(grid <= 1.0 + 1e-7) and np.all(np.diff(grid, axis=0) <= 1e-7)


def test_heatmap_script_writes_png_of_the_default_coupling_or_the_bonus(tmp_path, monkeypatch):
  drawn = []
  real = affordance_heatmap.plot_coupling_heatmap
  monkeypatch.setattr(
    affordance_heatmap,
    "plot_coupling_heatmap",
    lambda out, **kw: drawn.append(kw.get("tax_weight")) or real(out, **kw),
  )
  out = tmp_path / "fig" / "coupling.png"
  assert affordance_heatmap.main(["--out", str(out)]) == 0
  assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
  assert affordance_heatmap.main(["--out", str(tmp_path / "bonus.png"), "--bonus"]) == 0
  assert drawn == [0.1, None]  # the tasks' default (the tax at 0.1), then the bonus


def test_heatmap_unscored_panel_values(tmp_path):
  k_hat, a = affordance_heatmap.unscored_curve(num=11, weight=0.3)
  assert k_hat[0] == 0.0 and k_hat[-1] == 1.0
  assert a[0] == pytest.approx(1.0)  # compliant: MAPLE's affordance 1
  assert a[-1] == pytest.approx(1.0 - 0.3 * math.tanh(1.0), abs=1e-6)  # 3.43 a call at K_max
  assert np.all(np.diff(a) < 0) and np.all(a <= 1.0)
  out = tmp_path / "both.png"
  assert affordance_heatmap.main(["--out", str(out), "--couple-unscored", "--weight", "0.3"]) == 0
  assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
  taxed = tmp_path / "tax.png"
  assert (
    affordance_heatmap.main(["--out", str(taxed), "--couple-unscored", "--tax-weight", "0.1"]) == 0
  )
  assert taxed.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_coupling_box_scale_pays_compliance_only_near_the_keypoint():
  """``a_pos + w a_K a_bonus``: with the bonus's box at half MAPLE's 3 cm, a grasp 2.5 cm off
  keeps MAPLE's position term (1) and earns the bonus scaled by 1 - tanh(10 * 1 cm)."""
  point, kp = jnp.array([0.025, 0.0, 0.0]), jnp.zeros((1, 3))
  mask = jnp.array([True])
  a_pos = affordance.position_affordance(point, kp, mask, 0.03, 10.0)
  a_bonus = affordance.position_affordance(point, kp, mask, 0.015, 10.0)
  assert float(a_pos) == 1.0
  assert float(a_bonus) == pytest.approx(1.0 - math.tanh(0.1), rel=1e-5)
  a = affordance.coupled_affordance(a_pos, jnp.float32(0.8), 0.3, a_bonus)
  assert float(a) == pytest.approx(1.0 + 0.3 * 0.8 * (1.0 - math.tanh(0.1)), rel=1e-5)
  # Falling off 10x as fast (lambda 100): 1 cm past the inner box pays 1 - tanh(1) of the bonus.
  steep = affordance.position_affordance(point, kp, mask, 0.015, 100.0)
  assert float(steep) == pytest.approx(1.0 - math.tanh(1.0), rel=1e-5)
  # The bonus box as MAPLE's gives today's formula; never below the position term alone.
  same = affordance.coupled_affordance(jnp.float32(0.7), jnp.float32(0.4), 0.3, jnp.float32(0.7))
  assert float(same) == pytest.approx(float(affordance.coupled_affordance(0.7, 0.4, 0.3)))
  assert float(affordance.coupled_affordance(0.7, 0.4, 0.3, jnp.float32(0.0))) == pytest.approx(0.7)

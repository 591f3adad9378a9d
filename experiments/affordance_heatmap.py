"""The paper's affordance-coupling heatmap (fig. "Heatmap visualization of affordance coupling").

Coupled affordance ``a = a_pos (1 + w a_K)`` (SPEC "Affordances", ``impjax.affordance``) over
the distance from the reach point to a keypoint (0-0.3 m, along ``direction``) and the normalised
stiffness ``k_hat`` in [0, 1] (every axis at ``K = K_min + k_hat (K_max - K_min)``), computed with
:mod:`impjax.affordance` under ``jax.vmap``. Far from the keypoint the position term rules
whatever the stiffness; inside the box (distance <= tau) compliance earns a bonus of up to ``w``.
With ``--couple-unscored`` (the task default's ``couple_unscored``) a second panel draws the
term of the primitives no keypoint scores (atomic, the gripper, Door's reach), ``1 - w (1 - a_K)``,
as the reward penalty ``15 (1 - a)`` beside the placed primitives' over the stiffness. With
``--tax-weight W`` the placed term is the tax (``coupling_tax`` with ``coupling_tax_weight`` W),
``a_pos (1 - W (1 - a_K))``, never above MAPLE's ``a_pos``: by default the tasks' default (the
tax at 0.1 since session 33); ``--bonus`` draws the bonus.

``python -m experiments.affordance_heatmap --out FILE.png [--bonus]``
"""

from __future__ import annotations

import argparse
import pathlib
import sys

import jax
import jax.numpy as jnp
import numpy as np

import envs_mjx
from impjax import affordance


def _stiffness_affordance_at(k_hat, k_min: float, k_max: float, stiff_scale: float):
  """``a_K`` with every axis at ``K = K_min + k_hat (K_max - K_min)``."""
  stiffness = jnp.full((3,), k_min + k_hat * (k_max - k_min))
  return affordance.stiffness_affordance(stiffness, k_min, k_max, stiff_scale)


def coupling_grid(
  max_distance: float = 0.3,
  num: int = 121,
  tau: float = 0.06,
  pos_scale: float = 10.0,
  stiff_scale: float = 1.0,
  weight: float = affordance.COUPLING_WEIGHT,
  k_min: float = 10.0,
  k_max: float = 300.0,
  direction: tuple[float, float, float] = (1.0, 0.0, 0.0),
  tax_weight: float | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
  """``(distance (num,), k_hat (num,), affordance (num_k_hat, num_distance))``.

  ``tau`` is MAPLE's base box half-width (``aff_threshold = 0.06``) and ``pos_scale`` its tanh
  scale (10); ``stiff_scale``, ``weight`` are ``lambda_K = 1`` and the default ``w = 0.3``. The
  distance runs along ``direction`` (unit vector): the L1 box excess differs by direction.
  ``tax_weight``: the placed term is ``a_pos (1 - tax_weight (1 - a_K))`` (`coupling_tax`).
  """
  dist = jnp.linspace(0.0, max_distance, num)
  k_hat = jnp.linspace(0.0, 1.0, num)
  u = jnp.asarray(direction, dtype=jnp.float32)
  u = u / jnp.linalg.norm(u)
  keypoints = jnp.zeros((1, 3))
  mask = jnp.ones((1,), dtype=bool)

  def one(d, kh):
    a_pos = affordance.position_affordance(d * u, keypoints, mask, tau, pos_scale)
    a_k = _stiffness_affordance_at(kh, k_min, k_max, stiff_scale)
    if tax_weight is not None:
      return affordance.taxed_affordance(a_pos, a_k, tax_weight)
    return affordance.coupled_affordance(a_pos, a_k, weight)

  grid = jax.vmap(lambda kh: jax.vmap(lambda d: one(d, kh))(dist))(k_hat)
  return np.asarray(dist), np.asarray(k_hat), np.asarray(grid)


def unscored_curve(
  num: int = 121,
  stiff_scale: float = 1.0,
  weight: float = affordance.COUPLING_WEIGHT,
  k_min: float = 10.0,
  k_max: float = 300.0,
) -> tuple[np.ndarray, np.ndarray]:
  """``(k_hat (num,), affordance (num,))`` of a primitive no keypoint scores,
  ``1 - w (1 - a_K)`` (``impjax.affordance.unscored_coupled_affordance``)."""
  k_hat = jnp.linspace(0.0, 1.0, num)

  def one(kh):
    a_k = _stiffness_affordance_at(kh, k_min, k_max, stiff_scale)
    return affordance.unscored_coupled_affordance(a_k, weight)

  return np.asarray(k_hat), np.asarray(jax.vmap(one)(k_hat))


def plot_coupling_heatmap(
  out_path: str | pathlib.Path, couple_unscored: bool = False, **grid_kwargs
) -> pathlib.Path:
  """Writes the heatmap PNG (with colorbar) to ``out_path``; kwargs go to :func:`coupling_grid`.
  ``couple_unscored`` adds the unscored primitives' penalty over the stiffness as a second
  panel."""
  import matplotlib

  matplotlib.use("Agg")  # files only; never needs a display
  import matplotlib.pyplot as plt

  dist, k_hat, grid = coupling_grid(**grid_kwargs)
  out_path = pathlib.Path(out_path)
  out_path.parent.mkdir(parents=True, exist_ok=True)
  if couple_unscored:
    fig, (ax, ax_u) = plt.subplots(1, 2, figsize=(11, 4.5), width_ratios=(1.3, 1))
  else:
    fig, ax = plt.subplots(figsize=(6, 4.5))
  im = ax.imshow(
    grid,
    origin="lower",
    aspect="auto",
    extent=(dist[0], dist[-1], k_hat[0], k_hat[-1]),
    cmap="viridis",
    vmin=0.0,
    vmax=float(grid.max()),
  )
  tau = grid_kwargs.get("tau", 0.06)
  ax.axvline(tau, color="w", lw=1, ls="--", label=rf"box half-width $\tau$ = {tau:g} m")
  ax.legend(loc="upper right", fontsize=8)
  ax.set_xlabel("distance to keypoint (m)")
  ax.set_ylabel(r"normalised stiffness $\hat k$")
  weight = grid_kwargs.get("weight", affordance.COUPLING_WEIGHT)
  tax_w = grid_kwargs.get("tax_weight")
  placed = "1 + w\\,a_K" if tax_w is None else f"1 - {tax_w:g}(1 - a_K)"
  if tax_w is None:
    ax.set_title(f"coupled affordance $a_{{pos}}({placed})$, w = {weight:g}")
  else:
    ax.set_title(f"taxed affordance $a_{{pos}}({placed})$")
  fig.colorbar(im, ax=ax, label="affordance")
  if couple_unscored:
    k_hat_u, a_u = unscored_curve(weight=weight)
    ax_u.plot(
      k_hat_u, 15.0 * (1.0 - a_u), label="no keypoint (atomic, gripper, reach): $1 - w(1 - a_K)$"
    )
    ax_u.plot(k_hat, 15.0 * (1.0 - grid[:, 0]), label=f"placed, at the keypoint: ${placed}$")
    ax_u.axhline(0.0, color="k", lw=0.5)
    ax_u.set_xlabel(r"normalised stiffness $\hat k$")
    ax_u.set_ylabel("reward penalty $15(1 - a)$ a call")
    ax_u.set_title(
      f"penalty over stiffness, w = {weight:g}" + ("" if tax_w is None else " unscored")
    )
    ax_u.legend(loc="upper left", fontsize=8)
  fig.tight_layout()
  fig.savefig(out_path, dpi=120)
  plt.close(fig)
  return out_path


def main(argv: list[str] | None = None) -> int:
  parser = argparse.ArgumentParser(
    prog="python -m experiments.affordance_heatmap", description=__doc__.splitlines()[0]
  )
  parser.add_argument("--out", required=True, type=pathlib.Path, help="PNG path")
  parser.add_argument("--tau", type=float, default=0.06, help="box half-width (m)")
  parser.add_argument(
    "--weight", type=float, default=affordance.COUPLING_WEIGHT, help="coupling weight w"
  )
  parser.add_argument("--max-distance", type=float, default=0.3, help="m")
  default = envs_mjx.default_config("lift")
  placed = parser.add_mutually_exclusive_group()
  placed.add_argument(
    "--tax-weight",
    type=float,
    default=default.coupling_tax_weight if default.coupling_tax else None,
    help="draw the placed term as the tax a_pos (1 - W (1 - a_K)) (coupling_tax) with weight W "
    "(default: the tasks' default, the tax at 0.1)",
  )
  placed.add_argument(
    "--bonus",
    action="store_true",
    help="draw the placed term as the compliance bonus a_pos (1 + w a_K) (coupling_tax off)",
  )
  parser.add_argument(
    "--couple-unscored",
    action=argparse.BooleanOptionalAction,
    default=default.couple_unscored,
    help="draw the unscored primitives' term too (default: the tasks' default)",
  )
  args = parser.parse_args(argv)
  path = plot_coupling_heatmap(
    args.out,
    couple_unscored=args.couple_unscored,
    tau=args.tau,
    weight=args.weight,
    max_distance=args.max_distance,
    tax_weight=None if args.bonus else args.tax_weight,
  )
  print(f"wrote {path}")
  return 0


if __name__ == "__main__":
  sys.exit(main())

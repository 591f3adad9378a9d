"""Synthetic kinesthetic demonstrations with known adaptive-stiffness gains.

Stands in for the paper's 15 human demonstrations (appendix D) so the beta/gamma fit
(:mod:`impjax.gains`) can be checked against ground truth. The "human" is a 3-D point mass of
``mass`` kg (a hand's effective endpoint mass) under a critically damped impedance law
``a = K o eps - 2 sqrt(K) o v + f_ext / m`` whose per-axis stiffness follows the adaptive law
in continuous time (integrated every physics substep, clipped to ``[k_min, k_max]``)::

    K_dot = beta |eps| - gamma E,   E = P * control_dt

where ``eps`` is the setpoint minus the hand position and ``P = sum_axes |F_i v_i|`` is the
power the arm consumes (``F = m (K o eps - D o v)`` plus the hand's weight on z: the joint-like
analogue of ``sum_j |tau_j qd_j|``), so ``E`` is the energy per control step at the current
rate. The setpoint follows minimum-jerk straight lines (human-like, Flash & Hogan 1985) through
the motion's waypoints, then holds. Motions, cycled in equal numbers as in appendix D:

- ``reach``: free motion between two random points of MAPLE's workspace box;
- ``push``: the hand presses 1-3 cm into a table surface (spring-damper contact) and then
  slides 0.1-0.25 m against Coulomb friction plus a pushed object's friction;
- ``atomic``: a run of 4-6 small jogs (at most 5 cm per axis each), as when the atomic
  primitive is called repeatedly.

``f_ext`` holds the arm's viscous drag (``drag``: a backdriven arm's joint friction) and, in
push, the table's contact and friction forces.
Each sample (every ``control_dt``) records the columns that :mod:`impjax.gains` reads: ``t``,
``err_{x,y,z}``, ``energy`` (J consumed over the preceding sample interval; 0 at ``t = 0``),
``stiffness_{x,y,z}`` (1/s^2), and ``force_{x,y,z}`` + ``disp_{x,y,z}`` with
``force = K_h disp``, ``K_h = mass * K`` (N/m) and ``disp = eps`` -- so with the default mapping
of :mod:`impjax.gains` (human stiffness thresholds ``[mass k_min, mass k_max]`` = [30, 900] N/m
-> ``[k_min, k_max]``) the force path gives back the same K. Sensor noise: Gaussian with
standard deviation ``noise`` times each column's RMS over the demonstration (``t`` is exact).

Default gains ``beta = 3000 1/(s^3 m)``, ``gamma = 300 1/(s^3 J)``: with them K swings by
25-150 (1/s^2) within one motion, rising while the hand lags its setpoint and falling while it
spends energy (occasionally down to ``k_min``), with errors up to ~0.12 m and energies of
0.1-1 J per step, so both terms of the law are exercised. The controller's defaults (1000, 50)
also work but move K by only 15-90 and leave ``gamma`` weakly identified at 1 % noise.

CLI: ``python -m experiments.demos --out DIR --num 15 --beta B --gamma G --noise S --seed N``.
"""

from __future__ import annotations

import argparse
import dataclasses
import pathlib
import sys
from collections.abc import Mapping

import numpy as np

KINDS = ("reach", "push", "atomic")
AXES = ("x", "y", "z")
# MAPLE's global_xyz_bounds (reference/maple_robosuite.md §1.4): where the hand may start/go.
WORKSPACE = np.array([[-0.30, -0.30, 0.80], [0.15, 0.30, 0.95]])
GRAVITY = 9.81


@dataclasses.dataclass(frozen=True)
class DemoConfig:
  """Simulated demonstrator. Units: m, s, kg, J; stiffness mass-normalised (1/s^2)."""

  beta: float = 3000.0  # 1/(s^3 m)
  gamma: float = 300.0  # 1/(s^3 J)
  k_min: float = 10.0
  k_max: float = 300.0
  k_init: tuple[float, float] = (30.0, 150.0)  # initial K per axis, uniform
  mass: float = 3.0  # kg, effective hand mass; K_h = mass * K in N/m (30-900 N/m)
  drag: float = 20.0  # N s/m, viscous resistance of the backdriven arm (joint friction)
  control_dt: float = 0.1  # sample period = the controller's control step
  physics_dt: float = 0.002
  speed: tuple[float, float] = (0.15, 0.4)  # mean setpoint speed (m/s), uniform
  hold: float = 1.0  # s the setpoint holds the target after the motion
  noise: float = 0.01  # sensor noise, fraction of each column's RMS
  # Push: table contact and friction.
  surface_stiffness: float = 3000.0  # N/m
  surface_damping: float = 50.0  # N s/m
  friction: float = 0.5  # hand-table Coulomb coefficient
  object_mass: tuple[float, float] = (0.2, 1.0)  # kg, pushed object (friction 0.4)
  press_depth: tuple[float, float] = (0.01, 0.03)  # m the setpoint sits below the surface
  atomic_calls: tuple[int, int] = (4, 6)  # jogs per atomic demonstration


def _min_jerk(s: np.ndarray) -> np.ndarray:
  """Minimum-jerk progress 10 s^3 - 15 s^4 + 6 s^5 for s in [0, 1]."""
  s = np.clip(s, 0.0, 1.0)
  return s**3 * (10.0 - 15.0 * s + 6.0 * s**2)


def _plan(kind: str, rng: np.random.Generator, cfg: DemoConfig):
  """Waypoints (W, 3), segment durations (W - 1,) and the contact surface height (or None)."""
  lo, hi = WORKSPACE
  start = rng.uniform(lo, hi)
  speed = rng.uniform(*cfg.speed)
  surface = None
  if kind == "reach":
    target = rng.uniform(lo, hi)
    while np.linalg.norm(target - start) < 0.1:
      target = rng.uniform(lo, hi)
    points = [start, target]
  elif kind == "atomic":
    # A run of small jogs, as a demonstrator taps the atomic primitive several times.
    points = [start]
    for _ in range(rng.integers(*cfg.atomic_calls, endpoint=True)):
      points.append(points[-1] + rng.uniform(-0.05, 0.05, size=3))
  elif kind == "push":
    surface = start[2]
    direction = rng.normal(size=2)
    direction /= np.linalg.norm(direction)
    pressed = start.copy()
    pressed[2] = surface - rng.uniform(*cfg.press_depth)  # press into the table, then slide
    target = pressed.copy()
    target[:2] += direction * rng.uniform(0.1, 0.25)
    points = [start, pressed, target]
  else:
    raise ValueError(f"unknown motion {kind!r}; expected one of {KINDS}")
  points = np.asarray(points)
  durations = np.maximum(np.linalg.norm(np.diff(points, axis=0), axis=1) / speed, 0.3)
  return points, durations, surface


def _setpoint(t: float, points: np.ndarray, starts: np.ndarray, durations: np.ndarray):
  """Piecewise minimum-jerk straight lines through ``points``; holds the last one."""
  i = int(np.clip(np.searchsorted(starts, t, side="right") - 1, 0, len(durations) - 1))
  s = _min_jerk(np.asarray((t - starts[i]) / durations[i]))
  return points[i] + (points[i + 1] - points[i]) * s


def simulate_demo(
  kind: str, rng: np.random.Generator, cfg: DemoConfig = DemoConfig()
) -> dict[str, np.ndarray]:
  """One demonstration as a dict of equal-length columns (see the module docstring)."""
  points, durations, surface = _plan(kind, rng, cfg)
  starts = np.concatenate([[0.0], np.cumsum(durations)[:-1]])
  total = float(np.sum(durations)) + cfg.hold
  n_ctrl = int(np.ceil(total / cfg.control_dt))
  sub = int(round(cfg.control_dt / cfg.physics_dt))
  h = cfg.control_dt / sub
  obj_friction = 0.4 * rng.uniform(*cfg.object_mass) * GRAVITY if surface is not None else 0.0

  x = points[0].copy()
  v = np.zeros(3)
  k = rng.uniform(*cfg.k_init, size=3)
  m = cfg.mass
  weight = np.array([0.0, 0.0, m * GRAVITY])
  setpoint = lambda t: _setpoint(t, points, starts, durations)

  rows = {"t": [], "err": [], "energy": [], "stiffness": []}
  energy = 0.0
  for n in range(n_ctrl + 1):
    t0 = n * cfg.control_dt
    rows["t"].append(t0)
    rows["err"].append(setpoint(t0) - x)
    rows["energy"].append(energy)
    rows["stiffness"].append(k.copy())
    if n == n_ctrl:
      break
    energy = 0.0
    for i in range(sub):
      t = t0 + i * h
      eps = setpoint(t) - x
      d = 2.0 * np.sqrt(k)
      force = m * (k * eps - d * v)  # actuation (N)
      f_ext = -cfg.drag * v
      if surface is not None:
        pen = surface - x[2]
        if pen > 0.0:
          normal = max(cfg.surface_stiffness * pen - cfg.surface_damping * v[2], 0.0)
          f_ext[2] = normal
          speed = np.sqrt(v[0] ** 2 + v[1] ** 2 + 1e-4)  # smooth Coulomb (v0 = 1 cm/s)
          f_ext[:2] = -(cfg.friction * normal + obj_friction) * v[:2] / speed
      # Joint-like consumed power: the arm also carries the hand's weight (the robot's bias
      # torques), so moving up or down costs energy even at zero net force.
      power = float(np.sum(np.abs((force + weight) * v)))
      energy += power * h
      # The demonstrator's stiffness adapts continuously (explicit Euler per substep).
      k = np.clip(
        k + h * (cfg.beta * np.abs(eps) - cfg.gamma * power * cfg.control_dt), cfg.k_min, cfg.k_max
      )
      v = v + h * (force + f_ext) / m
      x = x + h * v

  err = np.asarray(rows["err"])
  stiff = np.asarray(rows["stiffness"])
  cols: dict[str, np.ndarray] = {"t": np.asarray(rows["t"]), "energy": np.asarray(rows["energy"])}
  for j, a in enumerate(AXES):
    cols[f"err_{a}"] = err[:, j]
    cols[f"stiffness_{a}"] = stiff[:, j]
    cols[f"disp_{a}"] = err[:, j]
    cols[f"force_{a}"] = m * stiff[:, j] * err[:, j]
  return cols


def add_noise(
  cols: Mapping[str, np.ndarray], noise: float, rng: np.random.Generator
) -> dict[str, np.ndarray]:
  """Gaussian sensor noise, ``noise`` x each column's RMS (``t`` untouched)."""
  out = {}
  for name, col in cols.items():
    if name == "t" or noise <= 0.0:
      out[name] = col.copy()
      continue
    rms = float(np.sqrt(np.mean(col**2)))
    out[name] = col + rng.normal(scale=noise * rms, size=col.shape)
  return out


def generate(
  num: int = 15, cfg: DemoConfig = DemoConfig(), seed: int = 0
) -> list[tuple[str, dict[str, np.ndarray]]]:
  """``num`` noisy demonstrations, motions cycled reach/push/atomic; ``[(name, columns)]``."""
  rng = np.random.default_rng(seed)
  demos = []
  for i in range(num):
    kind = KINDS[i % len(KINDS)]
    cols = add_noise(simulate_demo(kind, rng, cfg), cfg.noise, rng)
    demos.append((f"demo_{i:02d}_{kind}", cols))
  return demos


def write_demo(
  path: pathlib.Path, cols: Mapping[str, np.ndarray], fmt: str = "npz"
) -> pathlib.Path:
  """Writes one demonstration as ``.npz`` (one array per column) or ``.csv`` (header row)."""
  path = pathlib.Path(path).with_suffix("." + fmt)
  if fmt == "npz":
    np.savez(path, **{k: np.asarray(v) for k, v in cols.items()})
  elif fmt == "csv":
    names = list(cols)
    table = np.column_stack([np.asarray(cols[n], float) for n in names])
    np.savetxt(path, table, delimiter=",", header=",".join(names), comments="", fmt="%.10g")
  else:
    raise ValueError(f"format must be 'npz' or 'csv', got {fmt!r}")
  return path


def main(argv: list[str] | None = None) -> int:
  parser = argparse.ArgumentParser(
    prog="python -m experiments.demos", description=__doc__.splitlines()[0]
  )
  parser.add_argument("--out", required=True, type=pathlib.Path, help="output directory")
  parser.add_argument("--num", type=int, default=15, help="number of demonstrations")
  parser.add_argument("--beta", type=float, default=DemoConfig.beta, help="true beta")
  parser.add_argument("--gamma", type=float, default=DemoConfig.gamma, help="true gamma")
  parser.add_argument(
    "--noise", type=float, default=DemoConfig.noise, help="sensor noise, fraction of column RMS"
  )
  parser.add_argument("--seed", type=int, default=0)
  parser.add_argument("--format", choices=("npz", "csv"), default="npz")
  args = parser.parse_args(argv)
  cfg = DemoConfig(beta=args.beta, gamma=args.gamma, noise=args.noise)
  args.out.mkdir(parents=True, exist_ok=True)
  for name, cols in generate(args.num, cfg, args.seed):
    path = write_demo(args.out / name, cols, args.format)
    k = np.stack([cols[f"stiffness_{a}"] for a in AXES])
    print(f"{path}  {len(cols['t'])} samples  K {k.min():6.1f}..{k.max():6.1f}")
  print(f"true beta={cfg.beta:g} gamma={cfg.gamma:g} noise={cfg.noise:g}")
  return 0


if __name__ == "__main__":
  sys.exit(main())

"""Least-squares fit of the adaptive-stiffness gains from demonstrations (paper appendix D).

The adaptive law ``K_dot = beta |eps| - gamma E`` (SPEC "Adaptive stiffness") is linear in
``(beta, gamma)``, so each demonstration gives an ordinary least-squares problem: stack every
axis's samples as rows ``K_dot = [|eps|, -E] @ [beta, gamma]`` and solve. As in appendix D the
demonstrations are fitted one by one and the gains averaged.

Demonstration format
--------------------
One file per demonstration: ``.npz`` (one 1-D array per column) or ``.csv`` (a header row of
column names, comma separated). Columns, all of equal length, one row per sample:

- ``t``: time (s), strictly increasing (need not be uniform).
- ``err_<axis>``: feedback error, target minus measured (m; rad for a yaw axis), for any subset
  of axes (``err_x``, ``err_z``, ... ; the axis names are whatever follows ``err_``).
- ``energy``: mechanical energy consumed over the interval ending at this sample (J; the first
  row's value is unused by the central scheme), **or** ``power``: consumed power at the sample
  (W). Either is converted to the energy per control step ``E = P * control_dt`` that the
  controller sees, so ``gamma`` comes out in the controller's units whatever the sample rate.
- per axis, either ``stiffness_<axis>`` (mass-normalised K, 1/s^2), or ``force_<axis>`` (N)
  and ``disp_<axis>`` (m), from which the stiffness follows as in appendix D: the human arm
  stiffness ``K_h = F_h / dx`` (Dou et al.) is mapped linearly onto normalised stiffness,
  ``K = K_lo + (K_h - K_h,lo) (K_hi - K_lo) / (K_h,hi - K_h,lo)`` (thresholds ``kh_range`` ->
  ``k_range``). The paper's printed equation maps the force ``F_h`` itself between force
  thresholds; ``map_from="force"`` does that literally (thresholds ``f_range``). Samples with
  ``|dx| < min_disp`` give no usable ``F/dx`` and are left out of the fit.

Derivative schemes
------------------
- ``central`` (default, for continuous demonstrators such as a human): at interior samples
  ``K_dot_i = (K_{i+1} - K_{i-1}) / (t_{i+1} - t_{i-1})`` -- exactly the mean of K_dot over
  that window -- regressed on the window means of ``|eps|`` (Simpson's rule on the three
  samples) and of the power (``(E_i + E_{i+1}) / (t_{i+1} - t_{i-1})``, exact; times
  ``control_dt``), so all three cover the same interval (4th-order consistent).
- ``forward`` (for logs of the discrete controller, ``K_{n+1} = K_n + dt (beta |eps_n| - gamma
  E_n)``): ``K_dot_n = (K_{n+1} - K_n) / dt`` against ``|eps_n|`` and ``E_n``. Exact on such logs.

Optional smoothing (``smooth`` > 1) applies one centred moving average to ``K_dot`` *and* the
regressors: a linear filter on both sides of a linear model leaves ``beta, gamma`` unchanged
while averaging out the noise that differentiation amplifies. Samples where K sits within
``saturation_margin`` of the bounds ``k_range`` are dropped (``exclude_saturated``): a clipped
controller's K does not follow the law there.
"""

from __future__ import annotations

import dataclasses
import pathlib
from collections.abc import Mapping, Sequence

import numpy as np

from impjax import validation as v

SCHEMES = ("central", "forward")


class DemoFormatError(ValueError):
  """A demonstration file lacks required columns or has malformed ones."""


FORMAT_HELP = (
  "a demonstration needs columns 't', 'err_<axis>' for one or more axes, 'energy' (J per "
  "sample interval) or 'power' (W), and per axis either 'stiffness_<axis>' or both "
  "'force_<axis>' and 'disp_<axis>'"
)


@dataclasses.dataclass(frozen=True)
class Demo:
  """One demonstration: a name and its columns (1-D float arrays of equal length)."""

  name: str
  columns: Mapping[str, np.ndarray]


@dataclasses.dataclass(frozen=True)
class FitOptions:
  """How samples are turned into least-squares rows (see the module docstring)."""

  scheme: str = "central"
  smooth: int = 1  # centred moving-average window (odd); 1 = none
  control_dt: float = 0.1  # s; E = power * control_dt
  k_range: tuple[float, float] = (10.0, 300.0)  # normalised stiffness [K_lo, K_hi] (1/s^2)
  kh_range: tuple[float, float] = (30.0, 900.0)  # human arm stiffness thresholds (N/m)
  f_range: tuple[float, float] = (0.0, 30.0)  # force thresholds (N), map_from="force"
  map_from: str = "stiffness"  # "stiffness": map K_h = F/dx; "force": map F_h (paper's eq.)
  min_disp: float = 0.005  # m; |dx| below this gives no usable F/dx
  exclude_saturated: bool = True
  saturation_margin: float = 0.01  # fraction of the k_range width
  axes: tuple[str, ...] | None = None  # None: every axis with an err_ column

  def __post_init__(self):
    if self.scheme not in SCHEMES:
      raise ValueError(f"scheme must be one of {SCHEMES}, got {self.scheme!r}")
    if self.map_from not in ("stiffness", "force"):
      raise ValueError(f"map_from must be 'stiffness' or 'force', got {self.map_from!r}")
    if not v.is_int(self.smooth) or self.smooth < 1 or self.smooth % 2 == 0:
      raise ValueError(f"smooth must be an odd window >= 1, got {self.smooth}")
    v.check_fields(self, FIT_CHECKS)


FIT_CHECKS: dict[str, v.Kind] = {
  "control_dt": v.POSITIVE,
  "k_range": v.ordered_pair(v.FINITE, strict=True),
  "kh_range": v.ordered_pair(v.FINITE, strict=True),
  "f_range": v.ordered_pair(v.FINITE, strict=True),
  "min_disp": v.POSITIVE,
  "exclude_saturated": v.BOOL,
  "saturation_margin": v.NON_NEGATIVE,
  "axes": v.optional(v.sequence_of(v.STRING, non_empty=True)),
}


@dataclasses.dataclass(frozen=True)
class DemoFit:
  """Least-squares fit of one demonstration; arrays have one entry per regression row."""

  name: str
  beta: float
  gamma: float
  r2: float
  rmse: float  # of K_dot (1/s^3)
  time: np.ndarray  # s, the row's sample time
  axis: np.ndarray  # axis name per row
  k_dot: np.ndarray  # finite-difference K_dot (1/s^3)
  abs_err: np.ndarray  # |eps| regressor
  energy: np.ndarray  # E regressor (J per control step)
  predicted: np.ndarray  # beta |eps| - gamma E with this demo's own fit

  @property
  def num_samples(self) -> int:
    return int(self.k_dot.size)

  @property
  def residuals(self) -> np.ndarray:
    return self.k_dot - self.predicted


@dataclasses.dataclass(frozen=True)
class GainFit:
  """Per-demonstration fits and their average (the gains to use)."""

  beta: float  # mean over demonstrations (appendix D)
  gamma: float
  beta_std: float
  gamma_std: float
  r2: float  # of the averaged gains over every demonstration's rows pooled
  rmse: float
  demos: tuple[DemoFit, ...]
  skipped: tuple[tuple[str, str], ...]  # (name, reason) of demonstrations left out
  options: FitOptions

  def predict(self, abs_err: np.ndarray, energy: np.ndarray) -> np.ndarray:
    """``beta |eps| - gamma E`` with the averaged gains."""
    return self.beta * np.asarray(abs_err) - self.gamma * np.asarray(energy)

  def to_dict(self) -> dict:
    """JSON-ready summary (no per-row arrays)."""
    return {
      "beta": self.beta,
      "gamma": self.gamma,
      "beta_std": self.beta_std,
      "gamma_std": self.gamma_std,
      "r2": self.r2,
      "rmse": self.rmse,
      "num_demos": len(self.demos),
      "demos": [
        {
          "name": d.name,
          "beta": d.beta,
          "gamma": d.gamma,
          "r2": d.r2,
          "rmse": d.rmse,
          "num_samples": d.num_samples,
        }
        for d in self.demos
      ],
      "skipped": [{"name": n, "reason": r} for n, r in self.skipped],
      "options": dataclasses.asdict(self.options),
    }


# --- Loading ------------------------------------------------------------------------------------


def load_demo(path: str | pathlib.Path) -> Demo:
  """Reads one ``.npz`` or ``.csv`` demonstration (columns are not checked here)."""
  path = pathlib.Path(path)
  if not path.is_file():
    raise FileNotFoundError(f"no demonstration file {path}")
  suffix = path.suffix.lower()
  if suffix == ".npz":
    with np.load(path) as data:
      cols = {k: np.asarray(data[k], dtype=float).reshape(-1) for k in data.files}
  elif suffix == ".csv":
    with path.open() as f:
      header = f.readline().strip()
    names = [n.strip() for n in header.split(",")]
    table = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    if table.shape[1] != len(names):
      raise DemoFormatError(f"{path}: {len(names)} header names but {table.shape[1]} columns")
    cols = {n: table[:, j].astype(float) for j, n in enumerate(names)}
  else:
    raise DemoFormatError(f"{path}: expected a .npz or .csv file")
  return Demo(name=path.stem, columns=cols)


def load_demos(paths: Sequence[str | pathlib.Path]) -> list[Demo]:
  """Loads files; a directory contributes its ``*.npz`` and ``*.csv`` files in name order."""
  files: list[pathlib.Path] = []
  for p in map(pathlib.Path, paths):
    if p.is_dir():
      found = sorted(q for q in p.iterdir() if q.suffix.lower() in (".npz", ".csv"))
      if not found:
        raise FileNotFoundError(f"no .npz or .csv demonstrations in directory {p}")
      files.extend(found)
    else:
      files.append(p)
  return [load_demo(f) for f in files]


# --- Stiffness from force and displacement (appendix D) -----------------------------------------


def _linear_map(x: np.ndarray, src: tuple[float, float], dst: tuple[float, float]) -> np.ndarray:
  (a, b), (lo, hi) = src, dst
  return lo + (x - a) * (hi - lo) / (b - a)


def stiffness_from_force(
  force: np.ndarray, disp: np.ndarray, options: FitOptions = FitOptions()
) -> np.ndarray:
  """Normalised stiffness from interaction force and displacement (appendix D).

  ``map_from="stiffness"``: ``K_h = F / dx``, mapped ``kh_range -> k_range``. ``"force"``: the
  force itself mapped ``f_range -> k_range`` (the paper's printed equation). Values outside
  the thresholds extrapolate linearly (no clipping, which would hide the law's slope). Samples
  with ``|dx| < min_disp`` are NaN in the stiffness path.
  """
  f = np.asarray(force, dtype=float)
  dx = np.asarray(disp, dtype=float)
  if options.map_from == "force":
    return _linear_map(f, options.f_range, options.k_range)
  ok = np.abs(dx) >= options.min_disp
  with np.errstate(divide="ignore", invalid="ignore"):
    k_h = np.where(ok, f / np.where(ok, dx, 1.0), np.nan)
  return _linear_map(k_h, options.kh_range, options.k_range)


# --- Rows of the least-squares problem ----------------------------------------------------------


def _axes(demo: Demo, options: FitOptions) -> list[str]:
  cols = demo.columns
  found = [k[len("err_") :] for k in cols if k.startswith("err_")]
  axes = found if options.axes is None else list(options.axes)
  missing = [] if "t" in cols else ["t"]
  if "energy" not in cols and "power" not in cols:
    missing.append("energy (or power)")
  if not axes:
    missing.append("err_<axis>")
  for a in axes:
    if f"err_{a}" not in cols:
      missing.append(f"err_{a}")
    if f"stiffness_{a}" not in cols and not (f"force_{a}" in cols and f"disp_{a}" in cols):
      missing.append(f"stiffness_{a} (or force_{a} + disp_{a})")
  if missing:
    raise DemoFormatError(
      f"demonstration {demo.name!r}: missing column(s) {', '.join(missing)}; {FORMAT_HELP}. "
      f"Columns present: {', '.join(sorted(cols)) or 'none'}."
    )
  return axes


def _window_mean(x: np.ndarray, window: int) -> np.ndarray:
  """Centred moving average along axis 0, same length; NaN wherever the window is incomplete
  or touches a NaN (so dropped samples never leak into their neighbours)."""
  if window == 1:
    return x
  kernel = np.ones(window) / window
  half = window // 2
  out = np.full(x.shape, np.nan)
  if x.shape[0] < window:
    return out
  flat = x.reshape(x.shape[0], -1)
  res = np.stack([np.convolve(flat[:, j], kernel, mode="valid") for j in range(flat.shape[1])], 1)
  out.reshape(x.shape[0], -1)[half : x.shape[0] - half] = res
  return out


def demo_rows(demo: Demo, options: FitOptions = FitOptions()) -> dict[str, np.ndarray]:
  """The regression rows of one demonstration, axes stacked.

  Returns a dict of equal-length arrays ``time, axis, k_dot, abs_err, energy`` (rows with a
  dropped sample already removed). Raises :class:`DemoFormatError` for missing columns.
  """
  axes = _axes(demo, options)
  cols = demo.columns
  t = np.asarray(cols["t"], dtype=float)
  n = t.size
  for name, c in cols.items():
    if np.asarray(c).size != n:
      raise DemoFormatError(
        f"demonstration {demo.name!r}: column {name!r} has {c.size} rows, t {n}"
      )
  if n < 3:
    raise DemoFormatError(f"demonstration {demo.name!r}: needs at least 3 samples, has {n}")
  dt = np.diff(t)
  if np.any(dt <= 0):
    raise DemoFormatError(f"demonstration {demo.name!r}: 't' must be strictly increasing")

  stiff = []
  for a in axes:
    if f"stiffness_{a}" in cols:
      stiff.append(np.asarray(cols[f"stiffness_{a}"], dtype=float))
    else:
      stiff.append(stiffness_from_force(cols[f"force_{a}"], cols[f"disp_{a}"], options))
  k = np.stack(stiff, axis=1)  # (n, A)
  err = np.abs(np.stack([np.asarray(cols[f"err_{a}"], dtype=float) for a in axes], axis=1))
  if options.exclude_saturated:
    lo, hi = options.k_range
    margin = options.saturation_margin * (hi - lo)
    k = np.where((k <= lo + margin) | (k >= hi - margin), np.nan, k)

  power = "power" in cols
  if power:
    p = np.asarray(cols["power"], dtype=float)
  else:
    e = np.asarray(cols["energy"], dtype=float)
  if options.scheme == "central":
    span = t[2:] - t[:-2]
    k_dot = (k[2:] - k[:-2]) / span[:, None]
    # Window mean of |eps| by Simpson's rule (non-uniform form): with the exact window means of
    # K_dot and power this keeps the fit consistent to 4th order in the sample spacing.
    h1, h2 = dt[:-1, None], dt[1:, None]
    eps = (
      (2.0 - h2 / h1) * err[:-2]
      + (h1 + h2) ** 2 / (h1 * h2) * err[1:-1]
      + (2.0 - h1 / h2) * err[2:]
    ) / 6.0
    # Mean power over [t_{i-1}, t_{i+1}]: exactly the window the central difference spans.
    energy = p[1:-1] if power else (e[1:-1] + e[2:]) / span
    time = t[1:-1]
  else:
    k_dot = (k[1:] - k[:-1]) / dt[:, None]
    eps = err[:-1]
    # E_n is the energy of the interval that ends at t_n; the first sample reuses dt_0.
    energy = p[:-1] if power else e[:-1] / np.concatenate([dt[:1], dt[:-1]])
    time = t[:-1]
  energy = energy * options.control_dt

  w = options.smooth
  k_dot = _window_mean(k_dot, w)
  eps = _window_mean(eps, w)
  energy = _window_mean(energy, w)

  m = k_dot.shape[0]
  rows = {
    "time": np.tile(time, len(axes)),
    "axis": np.repeat(np.asarray(axes), m),
    "k_dot": k_dot.T.reshape(-1),
    "abs_err": eps.T.reshape(-1),
    "energy": np.tile(energy, len(axes)),
  }
  ok = np.isfinite(rows["k_dot"]) & np.isfinite(rows["abs_err"]) & np.isfinite(rows["energy"])
  return {key: v[ok] for key, v in rows.items()}


# --- Fitting ------------------------------------------------------------------------------------


def _r2(y: np.ndarray, pred: np.ndarray) -> float:
  ss_tot = float(np.sum((y - np.mean(y)) ** 2))
  ss_res = float(np.sum((y - pred) ** 2))
  return 1.0 - ss_res / ss_tot if ss_tot > 0 else float("nan")


def fit_demo(demo: Demo, options: FitOptions = FitOptions()) -> DemoFit:
  """Least-squares ``(beta, gamma)`` of one demonstration (axes stacked).

  Raises ``ValueError`` if the rows cannot determine both gains (too few usable samples, or
  ``|eps|`` and ``E`` collinear)."""
  rows = demo_rows(demo, options)
  x = np.stack([rows["abs_err"], -rows["energy"]], axis=1)
  y = rows["k_dot"]
  if y.size < 2:
    raise ValueError(f"{y.size} usable sample(s)")
  coef, _, rank, _ = np.linalg.lstsq(x, y, rcond=None)
  if rank < 2:
    raise ValueError("|eps| and E are collinear (or zero): gains not identifiable")
  beta, gamma = (float(c) for c in coef)
  pred = x @ coef
  return DemoFit(
    name=demo.name,
    beta=beta,
    gamma=gamma,
    r2=_r2(y, pred),
    rmse=float(np.sqrt(np.mean((y - pred) ** 2))),
    time=rows["time"],
    axis=rows["axis"],
    k_dot=y,
    abs_err=rows["abs_err"],
    energy=rows["energy"],
    predicted=pred,
  )


def fit_gains(
  demos: Sequence[Demo | str | pathlib.Path], options: FitOptions = FitOptions()
) -> GainFit:
  """Fits each demonstration, then averages ``beta`` and ``gamma`` over them (appendix D).

  ``demos`` may mix :class:`Demo` objects and file/directory paths. Missing columns raise
  :class:`DemoFormatError` (naming them); a demonstration whose gains are not identifiable
  is skipped and listed in ``GainFit.skipped``; if none is usable, ``ValueError``.
  """
  loaded: list[Demo] = []
  for d in demos:
    loaded.extend([d] if isinstance(d, Demo) else load_demos([d]))
  if not loaded:
    raise ValueError("no demonstrations given")

  fits: list[DemoFit] = []
  skipped: list[tuple[str, str]] = []
  for d in loaded:
    try:
      fits.append(fit_demo(d, options))
    except DemoFormatError:
      raise
    except ValueError as e:
      skipped.append((d.name, str(e)))
  if not fits:
    reasons = "; ".join(f"{n}: {r}" for n, r in skipped)
    raise ValueError(f"no demonstration could be fitted ({reasons})")

  betas = np.array([f.beta for f in fits])
  gammas = np.array([f.gamma for f in fits])
  beta, gamma = float(np.mean(betas)), float(np.mean(gammas))
  y = np.concatenate([f.k_dot for f in fits])
  pred = beta * np.concatenate([f.abs_err for f in fits]) - gamma * np.concatenate(
    [f.energy for f in fits]
  )
  return GainFit(
    beta=beta,
    gamma=gamma,
    beta_std=float(np.std(betas)),
    gamma_std=float(np.std(gammas)),
    r2=_r2(y, pred),
    rmse=float(np.sqrt(np.mean((y - pred) ** 2))),
    demos=tuple(fits),
    skipped=tuple(skipped),
    options=options,
  )


# --- Plot ---------------------------------------------------------------------------------------


def plot_residuals(fit: GainFit, out_path: str | pathlib.Path) -> pathlib.Path:
  """PNG with measured vs predicted ``K_dot`` (averaged gains) and residuals over time, one
  colour per demonstration."""
  import matplotlib

  matplotlib.use("Agg")  # files only; never needs a display
  import matplotlib.pyplot as plt

  out_path = pathlib.Path(out_path)
  out_path.parent.mkdir(parents=True, exist_ok=True)
  fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(11, 4.5))
  cmap = plt.get_cmap("tab20")
  lo, hi = np.inf, -np.inf
  for i, d in enumerate(fit.demos):
    pred = fit.predict(d.abs_err, d.energy)
    c = cmap(i % 20)
    ax0.scatter(pred, d.k_dot, s=6, color=c, alpha=0.7, label=d.name)
    ax1.scatter(d.time, d.k_dot - pred, s=6, color=c, alpha=0.7)
    lo, hi = min(lo, pred.min(), d.k_dot.min()), max(hi, pred.max(), d.k_dot.max())
  ax0.plot([lo, hi], [lo, hi], "k--", lw=1)
  ax0.set_xlabel(r"predicted $\beta|\epsilon| - \gamma E$ (1/s$^3$)")
  ax0.set_ylabel(r"demonstrated $\dot K$ (1/s$^3$)")
  ax0.set_title(f"beta={fit.beta:.4g}, gamma={fit.gamma:.4g}, R$^2$={fit.r2:.3f}")
  ax1.axhline(0.0, color="k", lw=1)
  ax1.set_xlabel("t (s)")
  ax1.set_ylabel(r"residual $\dot K$ (1/s$^3$)")
  ax1.set_title(f"residuals (rmse {fit.rmse:.3g})")
  if len(fit.demos) <= 20:
    ax0.legend(fontsize=6, ncol=2, markerscale=2)
  fig.tight_layout()
  fig.savefig(out_path, dpi=120)
  plt.close(fig)
  return out_path

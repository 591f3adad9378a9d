"""Figure helpers for the sweep and the paper reproduction (matplotlib, Agg: files only).

Every function takes plain host data (lists / numpy arrays), writes one PNG and returns its
path, so the drivers stay testable with small fake results. Missing values (NaN) are drawn as
blank cells or absent bars, never as zeros.
"""

from __future__ import annotations

import math
import pathlib
from collections.abc import Mapping, Sequence

import numpy as np

# The paper's colours for the primitives it names (grasp green, reach cyan, push red); the
# others get distinct neutral colours. Unknown names fall back to a cycle.
PRIMITIVE_COLORS = {
  "grasp": "#2ca02c",
  "reach": "#17becf",
  "reach_osc": "#1f77b4",
  "push": "#d62728",
  "atomic": "#7f7f7f",
  "open": "#ff7f0e",
  "close": "#9467bd",
}
_FALLBACK = ("#8c564b", "#e377c2", "#bcbd22", "#aec7e8", "#ffbb78", "#98df8a")
METHOD_COLORS = {
  "imp-hrl": "#1f77b4",
  "maple": "#ff7f0e",
  "case1": "#2ca02c",
  "case2": "#9467bd",
  "case3": "#8c564b",
}


def _plt():
  import matplotlib

  matplotlib.use("Agg")  # files only; never needs a display
  import matplotlib.pyplot as plt

  return plt


def compact_count(value: float, _pos: object = None) -> str:
  """Axis label of a large count: 250000 -> '250k', 3000000 -> '3M' (long tick labels of env
  steps run into each other on narrow panels)."""
  for scale, suffix in ((1e6, "M"), (1e3, "k")):
    if abs(value) >= scale:
      return f"{value / scale:g}{suffix}"
  return f"{value:g}"


def primitive_color(name: str, index: int = 0) -> str:
  return PRIMITIVE_COLORS.get(name, _FALLBACK[index % len(_FALLBACK)])


def _save(fig, path: str | pathlib.Path) -> pathlib.Path:
  path = pathlib.Path(path)
  path.parent.mkdir(parents=True, exist_ok=True)
  fig.savefig(path, dpi=120, bbox_inches="tight")
  _plt().close(fig)
  return path


def heatmap(
  values: np.ndarray,
  *,
  row_labels: Sequence[str],
  col_labels: Sequence[str],
  path: str | pathlib.Path,
  title: str = "",
  row_name: str = "",
  col_name: str = "",
  cbar_label: str = "",
  fmt: str = "{:.2f}",
  cmap: str = "viridis",
) -> pathlib.Path:
  """A [rows, cols] grid as an annotated heatmap; NaN cells are blank and marked "n/a"."""
  plt = _plt()
  v = np.asarray(values, dtype=float)
  if v.shape != (len(row_labels), len(col_labels)):
    raise ValueError(f"values {v.shape} != ({len(row_labels)}, {len(col_labels)}) labels")
  fig, ax = plt.subplots(figsize=(1.2 + 1.1 * len(col_labels), 1.0 + 0.8 * len(row_labels)))
  image = ax.imshow(np.ma.masked_invalid(v), cmap=cmap, aspect="auto", origin="lower")
  ax.set_xticks(range(len(col_labels)), [str(c) for c in col_labels])
  ax.set_yticks(range(len(row_labels)), [str(r) for r in row_labels])
  ax.set_xlabel(col_name)
  ax.set_ylabel(row_name)
  ax.set_title(title)
  finite = v[np.isfinite(v)]
  mid = float(finite.mean()) if finite.size else 0.0
  for i in range(v.shape[0]):
    for j in range(v.shape[1]):
      text = "n/a" if not math.isfinite(v[i, j]) else fmt.format(v[i, j])
      color = "black" if (not math.isfinite(v[i, j]) or v[i, j] > mid) else "white"
      ax.text(j, i, text, ha="center", va="center", color=color, fontsize=9)
  fig.colorbar(image, ax=ax, label=cbar_label)
  return _save(fig, path)


def grouped_bars(
  means: Mapping[str, Mapping[str, float]],
  stds: Mapping[str, Mapping[str, float]],
  *,
  path: str | pathlib.Path,
  ylabel: str,
  title: str = "",
) -> pathlib.Path:
  """Bars grouped by outer key (e.g. task), one bar per inner key (method), ± std error bars."""
  plt = _plt()
  groups = list(means)
  series = list(dict.fromkeys(s for g in groups for s in means[g]))
  width = 0.8 / max(len(series), 1)
  fig, ax = plt.subplots(figsize=(1.5 + 1.6 * len(groups), 3.2))
  for i, name in enumerate(series):
    x = np.arange(len(groups)) + (i - (len(series) - 1) / 2) * width
    m = [means[g].get(name, math.nan) for g in groups]
    s = [stds.get(g, {}).get(name, math.nan) for g in groups]
    s = [0.0 if not math.isfinite(e) else e for e in s]
    color = METHOD_COLORS.get(name)
    ax.bar(x, m, width, yerr=s, capsize=3, label=name, color=color)
  ax.set_xticks(range(len(groups)), groups)
  ax.set_ylabel(ylabel)
  ax.set_title(title)
  ax.legend(frameon=False)
  return _save(fig, path)


def sequence_rows(
  panels: Mapping[str, Sequence[Sequence[str]]],
  *,
  path: str | pathlib.Path,
  primitive_names: Sequence[str],
  scores: Mapping[str, float] | None = None,
) -> pathlib.Path:
  """One panel per key; each row a run's primitive sequence as coloured cells (the paper's
  compositionality figure). ``scores`` (compositionality per panel) go in the titles."""
  plt = _plt()
  from matplotlib.patches import Patch, Rectangle

  keys = list(panels)
  longest = max([len(s) for k in keys for s in panels[k]] + [1])
  fig, axes = plt.subplots(
    len(keys), 1, figsize=(1.5 + 0.35 * longest, 0.6 + 0.45 * 5 * len(keys)), squeeze=False
  )
  index = {n: i for i, n in enumerate(primitive_names)}
  for ax, key in zip(axes[:, 0], keys, strict=True):
    rows = panels[key]
    for r, seq in enumerate(rows):
      for c, name in enumerate(seq):
        color = primitive_color(name, index.get(name, 0))
        ax.add_patch(Rectangle((c, -r - 0.95), 1.0, 0.9, facecolor=color, edgecolor="white"))
    ax.set_xlim(0, longest)
    ax.set_ylim(-max(len(rows), 1), 0)
    ax.set_yticks([-r - 0.55 for r in range(len(rows))], [f"run {r + 1}" for r in range(len(rows))])
    ax.set_xlabel("primitive call")
    title = key
    if scores is not None and key in scores:
      ok = math.isfinite(scores[key])
      title += f"  (f_comp = {scores[key]:.2f})" if ok else "  (f_comp n/a: no successful run)"
    if not rows:
      title += "  (no runs)"
    ax.set_title(title, fontsize=10)
  handles = [Patch(color=primitive_color(n, i), label=n) for i, n in enumerate(primitive_names)]
  fig.legend(handles=handles, loc="upper center", ncol=len(handles), frameon=False)
  fig.tight_layout(rect=(0, 0, 1, 0.93))
  return _save(fig, path)


def learning_curves(
  panels: Mapping[str, Mapping[str, Mapping[str, object]]],
  *,
  path: str | pathlib.Path,
  xlabel: str = "env steps",
  ylabel: str = "normalised eval return",
) -> pathlib.Path:
  """One subplot per task; per method a mean line with a ±std band and the convergence point.

  ``panels[task][method]`` holds ``x``, ``mean``, ``std`` (equal-length sequences) and
  optionally ``converged_x`` (NaN or absent: never converged), ``converged_label`` and
  ``target`` (a dotted horizontal line, e.g. the paper's success rate).
  """
  plt = _plt()
  tasks = list(panels)
  fig, axes = plt.subplots(1, len(tasks), figsize=(0.5 + 3.6 * len(tasks), 3.0), squeeze=False)
  for ax, task in zip(axes[0], tasks, strict=True):
    for method, curve in panels[task].items():
      x = np.asarray(curve["x"], float)
      mean = np.asarray(curve["mean"], float)
      std = np.asarray(curve["std"], float)
      color = METHOD_COLORS.get(method)
      (line,) = ax.plot(x, mean, label=method, color=color)
      ax.fill_between(x, mean - std, mean + std, color=line.get_color(), alpha=0.2)
      target = curve.get("target")
      if target is not None:
        ax.axhline(float(target), color=line.get_color(), ls=":", lw=1)
      cx = float(curve.get("converged_x", math.nan))
      if math.isfinite(cx):
        ax.axvline(cx, color=line.get_color(), ls="--", lw=1)
        label = curve.get("converged_label")
        if label:
          ax.annotate(
            str(label),
            (cx, 0.05),
            rotation=90,
            fontsize=7,
            color=line.get_color(),
            xytext=(3, 0),
            textcoords="offset points",
          )
    ax.set_title(task)
    ax.set_xlabel(xlabel)
    ax.xaxis.set_major_formatter(compact_count)
    ax.set_ylim(-0.05, 1.05)
    ax.legend(frameon=False, fontsize=8)
  axes[0, 0].set_ylabel(ylabel)
  fig.tight_layout()
  return _save(fig, path)


def stiffness_profiles(
  panels: Mapping[str, Mapping[str, object]],
  *,
  path: str | pathlib.Path,
  control_dt: float | None = None,
) -> pathlib.Path:
  """One subplot per key: Kx, Ky, Kz over an episode on a background coloured by primitive.

  ``panels[key]`` holds ``stiffness`` ([T, A]; the first three columns are drawn),
  ``primitive`` ([T] names of the running primitive, one per control step) and
  ``primitive_names`` (legend order).
  """
  plt = _plt()
  from matplotlib.patches import Patch

  keys = list(panels)
  fig, axes = plt.subplots(len(keys), 1, figsize=(7.0, 0.6 + 2.2 * len(keys)), squeeze=False)
  for ax, key in zip(axes[:, 0], keys, strict=True):
    p = panels[key]
    k = np.asarray(p["stiffness"], float).reshape(len(p["primitive"]), -1)
    names = list(p["primitive_names"])
    steps = np.arange(k.shape[0], dtype=float)
    t = steps * control_dt if control_dt else steps
    dt = control_dt or 1.0
    for i, name in enumerate(p["primitive"]):
      color = primitive_color(name, names.index(name) if name in names else 0)
      ax.axvspan(t[i], t[i] + dt, color=color, alpha=0.25, lw=0)
    # Each value holds for its whole control step: repeat the last one to close the step.
    t_edges = np.append(t, t[-1] + dt) if t.size else t
    for a, label in zip(range(min(3, k.shape[1])), ("Kx", "Ky", "Kz"), strict=False):
      ax.step(t_edges, np.append(k[:, a], k[-1, a]), where="post", label=label)
    ax.set_title(key, fontsize=10)
    ax.set_ylabel("stiffness (1/s²)")
    used = [n for n in names if n in set(p["primitive"])]
    handles = ax.get_legend_handles_labels()[0] + [
      Patch(color=primitive_color(n, names.index(n)), alpha=0.25, label=n) for n in used
    ]
    ax.legend(handles=handles, fontsize=7, frameon=False, ncol=2, loc="upper right")
  axes[-1, 0].set_xlabel("time (s)" if control_dt else "control step")
  fig.tight_layout()
  return _save(fig, path)


def ablation_panels(
  convergence: Mapping[str, float],
  force_mean: Mapping[str, float],
  force_std: Mapping[str, float],
  *,
  path: str | pathlib.Path,
  title: str = "",
) -> pathlib.Path:
  """Appendix A's figure: convergence time and max interaction force per method, side by side."""
  plt = _plt()
  names = list(convergence)
  colors = [METHOD_COLORS.get(n) for n in names]
  fig, (a0, a1) = plt.subplots(1, 2, figsize=(8.0, 3.0))
  x = np.arange(len(names))  # numeric positions: a NaN bar must not drop its category
  a0.bar(x, [convergence[n] for n in names], color=colors)
  a0.set_ylabel("convergence (env steps)")
  errs = [force_std.get(n, math.nan) for n in names]
  a1.bar(
    x,
    [force_mean.get(n, math.nan) for n in names],
    yerr=[0.0 if not math.isfinite(e) else e for e in errs],
    capsize=3,
    color=colors,
  )
  a1.set_ylabel("max interaction force (N)")
  for ax in (a0, a1):
    ax.set_xticks(x, names)
  fig.suptitle(title)
  fig.tight_layout()
  return _save(fig, path)

"""``impjax fit-gains DEMOS... [--out gains.json] [--plot residuals.png]``.

Fits the adaptive-stiffness gains beta, gamma to kinesthetic demonstrations (paper appendix D;
file format in :mod:`impjax.gains` and ``docs/gains.md``), prints a per-demonstration table and
the average, and optionally writes the result as JSON and a residual plot.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys

from impjax import gains


def _pair(text: str) -> tuple[float, float]:
  try:
    lo, hi = (float(v) for v in text.split(","))
  except ValueError as e:
    raise argparse.ArgumentTypeError(f"expected LO,HI, got {text!r}") from e
  if not hi > lo:
    raise argparse.ArgumentTypeError(f"expected LO < HI, got {text!r}")
  return lo, hi


def add_arguments(parser: argparse.ArgumentParser) -> None:
  d = gains.FitOptions()
  parser.add_argument(
    "demos", nargs="+", type=pathlib.Path, help=".npz/.csv demonstrations or directories of them"
  )
  parser.add_argument("--out", type=pathlib.Path, help="write the fit as JSON here")
  parser.add_argument("--plot", type=pathlib.Path, help="write a residual plot (PNG) here")
  parser.add_argument(
    "--scheme",
    choices=gains.SCHEMES,
    default=d.scheme,
    help="K_dot finite differences: central (continuous demonstrator, default) or forward "
    "(logs of the discrete controller)",
  )
  parser.add_argument(
    "--smooth", type=int, default=d.smooth, help="odd moving-average window (default: none)"
  )
  parser.add_argument(
    "--control-dt",
    type=float,
    default=d.control_dt,
    help=f"controller period (s); E = power * control_dt (default {d.control_dt})",
  )
  parser.add_argument(
    "--k-range",
    type=_pair,
    default=d.k_range,
    metavar="LO,HI",
    help=f"normalised stiffness thresholds, also the saturation bounds (default {d.k_range})",
  )
  parser.add_argument(
    "--kh-range",
    type=_pair,
    default=d.kh_range,
    metavar="LO,HI",
    help=f"human stiffness thresholds F/dx in N/m (default {d.kh_range})",
  )
  parser.add_argument(
    "--map-from",
    choices=("stiffness", "force"),
    default=d.map_from,
    help="force/disp demos: map K_h = F/dx (default) or the force itself (paper's equation)",
  )
  parser.add_argument(
    "--f-range",
    type=_pair,
    default=d.f_range,
    metavar="LO,HI",
    help=f"force thresholds in N for --map-from force (default {d.f_range})",
  )
  parser.add_argument(
    "--min-disp",
    type=float,
    default=d.min_disp,
    help=f"smallest |dx| (m) for which F/dx is used (default {d.min_disp})",
  )
  parser.add_argument(
    "--keep-saturated", action="store_true", help="do not drop samples with K at the bounds"
  )
  parser.add_argument("--axes", help="comma-separated axes to fit (default: every err_<axis>)")


def _options(args: argparse.Namespace) -> gains.FitOptions:
  return gains.FitOptions(
    scheme=args.scheme,
    smooth=args.smooth,
    control_dt=args.control_dt,
    k_range=args.k_range,
    kh_range=args.kh_range,
    f_range=args.f_range,
    map_from=args.map_from,
    min_disp=args.min_disp,
    exclude_saturated=not args.keep_saturated,
    axes=tuple(a.strip() for a in args.axes.split(",")) if args.axes else None,
  )


def format_table(fit: gains.GainFit) -> str:
  """The per-demonstration table and the average, as printed by the CLI."""
  width = max([len("demonstration"), *(len(d.name) for d in fit.demos)])
  lines = [f"{'demonstration':<{width}}  {'rows':>5}  {'beta':>10}  {'gamma':>10}  {'R^2':>6}"]
  for d in fit.demos:
    lines.append(
      f"{d.name:<{width}}  {d.num_samples:>5d}  {d.beta:>10.4g}  {d.gamma:>10.4g}  {d.r2:>6.3f}"
    )
  lines.append("-" * len(lines[0]))
  lines.append(
    f"{f'average of {len(fit.demos)}':<{width}}  {'':>5}  {fit.beta:>10.4g}  {fit.gamma:>10.4g}"
    f"  {fit.r2:>6.3f}"
  )
  lines.append(f"{'std':<{width}}  {'':>5}  {fit.beta_std:>10.3g}  {fit.gamma_std:>10.3g}")
  for name, reason in fit.skipped:
    lines.append(f"skipped {name}: {reason}")
  lines.append("(average R^2: the averaged gains on every demonstration's rows)")
  return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
  try:
    options = _options(args)
    fit = gains.fit_gains(args.demos, options)
  except (gains.DemoFormatError, FileNotFoundError, ValueError) as e:
    print(f"impjax fit-gains: error: {e}", file=sys.stderr)
    return 2
  print(format_table(fit))
  if args.out is not None:
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(fit.to_dict(), indent=2) + "\n")
    print(f"wrote {args.out}")
  if args.plot is not None:
    print(f"wrote {gains.plot_residuals(fit, args.plot)}")
  return 0


def main(argv: list[str] | None = None) -> int:
  parser = argparse.ArgumentParser(prog="impjax fit-gains", description=__doc__.splitlines()[0])
  add_arguments(parser)
  return run(parser.parse_args(argv))


if __name__ == "__main__":
  sys.exit(main())

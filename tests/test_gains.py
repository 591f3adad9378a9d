"""beta/gamma fitting: recovery of known gains, force path, format errors, CLI."""

import json
import sys

import numpy as np
import pytest

from experiments import demos
from impjax import gains


def _demos(num=15, seed=0, **cfg):
  return [gains.Demo(n, c) for n, c in demos.generate(num, demos.DemoConfig(**cfg), seed)]


@pytest.mark.parametrize(
  "beta,gamma,seed", [(3000.0, 300.0, 0), (1500.0, 200.0, 1)], ids=["default", "other"]
)
def test_recovers_known_gains_from_noisy_demos(beta, gamma, seed):
  data = _demos(seed=seed, beta=beta, gamma=gamma, noise=0.01)
  fit = gains.fit_gains(data)
  assert len(fit.demos) == 15 and not fit.skipped
  assert fit.beta == pytest.approx(beta, rel=0.05)
  assert fit.gamma == pytest.approx(gamma, rel=0.05)
  # The average is the plain mean of the per-demonstration fits (appendix D).
  assert fit.beta == pytest.approx(np.mean([d.beta for d in fit.demos]))
  assert 0.8 < fit.r2 <= 1.0
  for d in fit.demos:
    np.testing.assert_allclose(d.residuals, d.k_dot - d.predicted)


def test_forward_scheme_inverts_the_discrete_controller_exactly():
  # A log of the project's own controller: K_{n+1} = K_n + dt (beta |eps_n| - gamma E_n).
  from impjax.control.adaptive import adaptive_stiffness_step

  rng = np.random.default_rng(0)
  n, dt, beta, gamma = 40, 0.1, 800.0, 90.0
  err = rng.uniform(-0.1, 0.1, size=(n, 2))
  energy = rng.uniform(0.0, 1.0, size=n)
  k = [np.array([100.0, 150.0])]
  for i in range(n - 1):
    step = adaptive_stiffness_step(
      k[-1], err[i], energy[i], beta=beta, gamma=gamma, dt=dt, k_min=10.0, k_max=300.0
    )
    k.append(np.asarray(step, dtype=float))
  k = np.stack(k)
  assert k.min() > 15 and k.max() < 295  # never clipped, so the law holds at every step
  cols = {"t": np.arange(n) * dt, "energy": energy}
  for j, a in enumerate("xy"):
    cols[f"err_{a}"], cols[f"stiffness_{a}"] = err[:, j], k[:, j]
  fit = gains.fit_gains([gains.Demo("log", cols)], gains.FitOptions(scheme="forward"))
  # float32 controller arithmetic: agreement to ~1e-4 relative.
  assert fit.beta == pytest.approx(beta, rel=1e-3)
  assert fit.gamma == pytest.approx(gamma, rel=1e-3)


def _stiffness_only(cols):
  return {k: v for k, v in cols.items() if not k.startswith(("force_", "disp_"))}


def _force_only(cols, force_of_k, disp):
  """The demo with each stiffness column replaced by force_<a> = force_of_k(K) and disp_<a>."""
  out = {k: v for k, v in cols.items() if not k.startswith(("stiffness_", "force_", "disp_"))}
  for a in "xyz":
    out[f"force_{a}"] = force_of_k(cols[f"stiffness_{a}"])
    out[f"disp_{a}"] = disp
  return out


def test_force_path_matches_stiffness_path_on_consistent_data():
  (name, cols), *_ = demos.generate(1, demos.DemoConfig(noise=0.0), seed=2)
  opts = gains.FitOptions()
  ref = gains.fit_gains([gains.Demo(name, _stiffness_only(cols))], opts)
  # K_h = F / dx mapped [30, 900] N/m -> [10, 300]: build F from K with a nonzero displacement.
  (kh_lo, kh_hi), (k_lo, k_hi) = opts.kh_range, opts.k_range
  disp = np.full(cols["t"].shape, 0.02)
  k_h = lambda k: kh_lo + (k - k_lo) * (kh_hi - kh_lo) / (k_hi - k_lo)
  fdemo = _force_only(cols, lambda k: k_h(k) * disp, disp)
  fit = gains.fit_gains([gains.Demo(name, fdemo)], opts)
  assert fit.beta == pytest.approx(ref.beta, rel=1e-9)
  assert fit.gamma == pytest.approx(ref.gamma, rel=1e-9)
  # The paper's literal mapping of the force itself, [0, 30] N -> [10, 300].
  f_opts = gains.FitOptions(map_from="force")
  f_lo, f_hi = f_opts.f_range
  f_of_k = lambda k: f_lo + (k - k_lo) * (f_hi - f_lo) / (k_hi - k_lo)
  fdemo2 = _force_only(cols, f_of_k, disp)
  fit2 = gains.fit_gains([gains.Demo(name, fdemo2)], f_opts)
  assert fit2.beta == pytest.approx(ref.beta, rel=1e-9)
  assert fit2.gamma == pytest.approx(ref.gamma, rel=1e-9)


def test_generator_force_columns_imply_its_stiffness():
  (name, cols), *_ = demos.generate(1, demos.DemoConfig(noise=0.0), seed=4)
  k = gains.stiffness_from_force(cols["force_x"], cols["disp_x"])
  ok = np.isfinite(k)
  assert ok.sum() > 10  # samples with |dx| < min_disp are NaN, the rest recover K
  np.testing.assert_allclose(k[ok], cols["stiffness_x"][ok], rtol=1e-9)
  assert np.all(np.abs(cols["disp_x"][~ok]) < gains.FitOptions().min_disp)


def test_missing_columns_are_named():
  cols = {"t": np.arange(5.0), "err_x": np.zeros(5), "stiffness_x": np.ones(5)}
  with pytest.raises(gains.DemoFormatError, match=r"energy \(or power\)") as e:
    gains.fit_gains([gains.Demo("d", cols)])
  assert "'t', 'err_<axis>'" in str(e.value)  # says what a demonstration needs
  cols = {"t": np.arange(5.0), "err_x": np.zeros(5), "energy": np.zeros(5), "force_x": np.ones(5)}
  with pytest.raises(gains.DemoFormatError, match=r"stiffness_x \(or force_x \+ disp_x\)"):
    gains.fit_gains([gains.Demo("d", cols)])
  with pytest.raises(gains.DemoFormatError, match=r"err_<axis>"):
    gains.fit_gains([gains.Demo("d", {"t": np.arange(5.0), "energy": np.zeros(5)})])


def test_power_column_and_csv_roundtrip(tmp_path):
  (name, cols), *_ = demos.generate(1, demos.DemoConfig(noise=0.0), seed=5)
  npz = demos.write_demo(tmp_path / name, cols, "npz")
  csv = demos.write_demo(tmp_path / name, cols, "csv")
  a, b = gains.fit_gains([npz]), gains.fit_gains([csv])
  assert a.beta == pytest.approx(b.beta, rel=1e-6)
  # Interval energy -> mean interval power: the same information as a power column.
  p = dict(cols)
  p["power"] = np.concatenate([[0.0], np.diff(cols["t"]) ** -1 * cols["energy"][1:]])
  del p["energy"]
  c = gains.fit_gains([gains.Demo(name, p)], gains.FitOptions(scheme="forward"))
  d = gains.fit_gains([gains.Demo(name, cols)], gains.FitOptions(scheme="forward"))
  assert c.beta == pytest.approx(d.beta, rel=1e-9)


def test_smoothing_keeps_noise_free_fit():
  data = _demos(num=3, noise=0.0)
  a = gains.fit_gains(data)
  b = gains.fit_gains(data, gains.FitOptions(smooth=5))
  assert b.beta == pytest.approx(a.beta, rel=0.02)
  assert b.gamma == pytest.approx(a.gamma, rel=0.02)


def test_cli_writes_json_and_plot(tmp_path, monkeypatch, capsys):
  from impjax import cli

  monkeypatch.setattr(sys, "argv", list(sys.argv))
  demo_dir = tmp_path / "demos"
  assert demos.main(["--out", str(demo_dir), "--num", "6", "--seed", "3"]) == 0
  out, png = tmp_path / "gains.json", tmp_path / "residuals.png"
  rc = cli.main(["fit-gains", str(demo_dir), "--out", str(out), "--plot", str(png)])
  assert rc == 0
  result = json.loads(out.read_text())
  assert result["num_demos"] == 6 and len(result["demos"]) == 6
  assert result["beta"] == pytest.approx(3000.0, rel=0.1)
  assert {"beta", "gamma", "r2", "num_samples", "name"} <= set(result["demos"][0])
  assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
  printed = capsys.readouterr().out
  assert "average of 6" in printed and "demo_00_reach" in printed


def test_cli_reports_missing_columns(tmp_path, monkeypatch, capsys):
  from impjax import cli

  monkeypatch.setattr(sys, "argv", list(sys.argv))
  bad = tmp_path / "bad.npz"
  np.savez(bad, t=np.arange(4.0), err_x=np.zeros(4))
  assert cli.main(["fit-gains", str(bad)]) == 2
  err = capsys.readouterr().err
  assert "missing column" in err and "stiffness_x" in err and "energy" in err

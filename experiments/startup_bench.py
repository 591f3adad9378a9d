"""Start-up benchmark: time to the first training epoch of ``impjax train``, cold and warm.

``python -m experiments.startup_bench [--json out/startup.json] [--tests] [-- TRAIN ARGS...]``

Runs ``impjax train`` (its defaults, plus any TRAIN ARGS) twice in fresh processes against one
empty persistent compilation cache: cold (empty cache), then warm (the cache the cold run
wrote). Each run stops after its first epoch (``--time-limit 0``) and writes ``startup.json``
(phase by phase: wall-clock, XLA compile/load seconds, programs served by the cache); this
prints them side by side and writes them to ``--json``. ``--tests`` also times the whole test
suite (``pytest -q``) cold and warm against another empty cache. Not a test: the figures
depend on the machine.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time


def _run_train(cache_dir: str, out: str, extra: list[str]) -> dict:
  env = {**os.environ, "IMPJAX_CACHE_DIR": cache_dir}
  cmd = [sys.executable, "-m", "impjax.cli", "train", "--out", out, "--no-progress"]
  cmd += ["--time-limit", "0", *extra]
  t0 = time.time()
  proc = subprocess.run(cmd, env=env, capture_output=True, text=True)
  wall = time.time() - t0
  if proc.returncode != 0:
    raise SystemExit(f"impjax train failed ({proc.returncode}):\n{proc.stderr[-2000:]}")
  with open(os.path.join(out, "startup.json")) as f:
    info = json.load(f)
  info["process_wall_s"] = wall
  return info


def _run_tests(cache_dir: str) -> float:
  env = {**os.environ, "IMPJAX_CACHE_DIR": cache_dir}
  t0 = time.time()
  proc = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider"], env=env)
  if proc.returncode != 0:
    raise SystemExit(f"pytest failed ({proc.returncode})")
  return time.time() - t0


def main(argv: list[str] | None = None) -> int:
  p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  p.add_argument("--json", default=None, help="write the results here")
  p.add_argument("--tests", action="store_true", help="also time the test suite cold and warm")
  p.add_argument("train_args", nargs="*", help="extra impjax train arguments (after --)")
  args = p.parse_args(argv)

  results: dict = {"train_args": args.train_args, "cpu_count": os.cpu_count()}
  with tempfile.TemporaryDirectory(prefix="impjax-startup-") as tmp:
    cache = os.path.join(tmp, "cache")
    for mode in ("cold", "warm"):
      print(f"impjax train, {mode} cache ...", flush=True)
      results[mode] = _run_train(cache, os.path.join(tmp, f"run-{mode}"), args.train_args)
    if args.tests:
      tcache = os.path.join(tmp, "test-cache")
      for mode in ("cold", "warm"):
        print(f"pytest -q, {mode} cache ...", flush=True)
        results[f"tests_{mode}_s"] = _run_tests(tcache)

  cold, warm = results["cold"], results["warm"]
  print(f"\n{'phase':<18} {'cold s':>8} {'(XLA)':>8} {'warm s':>8} {'(XLA)':>8} {'from cache':>11}")
  for rc, rw in zip(cold["phases"], warm["phases"], strict=True):
    print(
      f"{rc['phase']:<18} {rc['seconds']:8.1f} {rc['compile_s']:8.1f} {rw['seconds']:8.1f} "
      f"{rw['compile_s']:8.1f} {rw['cache_hits']:>5}/{rw['programs']:<5}"
    )
  print(f"{'first epoch at':<18} {cold['first_epoch_s']:8.1f} {'':>8} {warm['first_epoch_s']:8.1f}")
  pw = (cold["process_wall_s"], warm["process_wall_s"])
  print(f"{'whole process':<18} {pw[0]:8.1f} {'':>8} {pw[1]:8.1f}")
  if args.tests:
    c, w = results["tests_cold_s"], results["tests_warm_s"]
    print(f"{'test suite':<18} {c:8.1f} {'':>8} {w:8.1f}   (warm/cold {w / c:.2f})")
  if args.json:
    os.makedirs(os.path.dirname(os.path.abspath(args.json)), exist_ok=True)
    with open(args.json, "w") as f:
      json.dump(results, f, indent=1)
    print(f"wrote {args.json}")
  return 0


if __name__ == "__main__":
  sys.exit(main())

"""Every bad input gets a short, clear error before any work, and leaves nothing behind.

The property test calls each verb in this process (validation does no JAX work), with
`envs_mjx.make` replaced by a tripwire: a value that got past validation fails the test at once
instead of starting a compile. A few cases also run as real `impjax` subprocesses, and one tiny
CPU training checks that values at the edges of their ranges still work.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
import subprocess
import sys
import tempfile

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import envs_mjx
from envs_mjx.base import TASK_CHECKS, TaskConfig
from impjax import cli, gains
from impjax import validation as v
from impjax.agents import config as sac_config
from impjax.control import config as ctrl_config
from impjax.primitives import library as prim_library
from impjax.train_cli import RUN_CHECKS as TRAIN_CHECKS

CONFIG_CHECKS = [
  (TaskConfig, TASK_CHECKS),
  (ctrl_config.ControllerConfig, ctrl_config.CHECKS),
  (prim_library.PrimitiveConfig, prim_library.CHECKS),
  (sac_config.SACConfig, sac_config.CHECKS),
]


@pytest.mark.parametrize("cls, checks", CONFIG_CHECKS, ids=lambda c: getattr(c, "__name__", ""))
def test_every_config_field_declares_what_it_allows(cls, checks):
  unchecked, stale = v.unchecked_fields(cls, checks)
  assert not unchecked, f"{cls.__name__} fields without a check: {unchecked}"
  assert not stale, f"checks naming no {cls.__name__} field: {stale}"


@pytest.mark.parametrize("task", envs_mjx.names())
def test_defaults_are_valid(task):
  envs_mjx.default_config(task)
  for preset in sac_config.PRESETS:
    sac_config.get_config(preset)


# The Python API: ValueError naming the option, the value and what is allowed.
API_CASES = [
  ("env", {"horizon": "abc"}, "horizon must be a positive integer, got 'abc'"),
  ("env", {"horizon": -1}, "horizon must be a positive integer, got -1"),
  ("env", {"horizon": True}, "horizon must be a positive integer, got True"),
  ("env", {"horizon": 100.0}, "horizon must be a positive integer, got 100.0"),
  ("env", {"beta": -5}, "beta must be a finite number >= 0, got -5"),
  ("env", {"gamma": math.nan}, "gamma must be a finite number >= 0, got nan"),
  ("env", {"adaptive": 1}, "adaptive must be true or false, got 1"),
  ("env", {"coupling_weight": 1.5}, r"coupling_weight must be a number in \[0, 1\]"),
  ("env", {"table_friction": (1.2, 0.5)}, r"table_friction must be a pair \[lo, hi\] with lo <="),
  ("env", {"xyz_bounds": ((0, 0, 0), (1, 1))}, "xyz_bounds must be a pair"),
  ("env", {"max_calls": (1, 2)}, "max_calls must be a list of 7 values, each a positive integer"),
  ("env", {"skills": ("reach", "fly")}, "unknown skill 'fly'; valid skills: atomic"),
  ("env", {"skills": ()}, "skills must be a non-empty list"),
  ("env", {"backend": "gpu"}, "unknown backend 'gpu'; valid backends: mjx, c"),
  ("env", {"inverse": "qr"}, "controller.inverse must be one of"),
  ("env", {"k_min": 400.0}, r"need 0 < k_min < k_max, got \[400.0, 300.0\]"),
  ("env", {"k_max": 1e6}, "unstable"),
  ("env", {"sim_dt": 0.0}, "sim_dt must be a positive finite number, got 0.0"),
  ("env", {"control_dt": 0.0123}, "whole multiple"),
  ("env", {"sim_dt": 1e-7}, "physics substeps per control step; at most 1000"),
  ("env", {"method": "mapel"}, "unknown method 'mapel'"),
  ("env", {"coupling_tax": True, "coupling_box_scale": 0.5}, "coupling_tax replaces"),
  ("env", {"coupling_tax": True, "coupling_box_decay": 100.0}, "coupling_tax replaces"),
  ("env", {"coupling_tax": True, "coupling_unscored_bonus": True}, "coupling_tax removes"),
  ("env", {"coupling_box_scale": 0.5}, r"turn coupling_tax off \(--env coupling_tax=false\)"),
  ("env", {"coupling_tax": True, "coupling_tax_weight": 1.5}, "coupling_tax_weight"),
  ("sac", {"batch_size": 0}, "batch_size must be a positive integer, got 0"),
  ("sac", {"batch_size": "abc"}, "batch_size must be a positive integer, got 'abc'"),
  ("sac", {"batch_size": True}, "batch_size must be a positive integer, got True"),
  ("sac", {"discount": 1.5}, r"discount must be a number in \(0, 1\], got 1.5"),
  ("sac", {"discount": 0}, r"discount must be a number in \(0, 1\], got 0"),
  ("sac", {"tau": math.inf}, r"tau must be a number in \(0, 1\], got inf"),
  ("sac", {"policy_learning_rate": -1e-3}, "policy_learning_rate must be a positive finite"),
  ("sac", {"policy_hidden_layer_sizes": 256}, "policy_hidden_layer_sizes must be a list"),
  ("sac", {"max_alpha": 0}, r"max_alpha must be positive \(or None for no cap\), got 0"),
  ("sac", {"entropy_schedule_env_steps": -1}, "entropy_schedule_env_steps must be an integer >= 0"),
  ("sac", {"terminals_all_false": "yes"}, "terminals_all_false must be true or false"),
  ("fit", {"control_dt": -1.0}, "control_dt must be a positive finite number, got -1.0"),
  ("fit", {"smooth": 2}, "smooth must be an odd window >= 1, got 2"),
]


@pytest.mark.parametrize("what, kwargs, message", API_CASES, ids=lambda x: str(x)[:40])
def test_python_api_raises_value_error(what, kwargs, message):
  build = {
    "env": lambda: envs_mjx.default_config("lift", **kwargs),
    "sac": lambda: sac_config.get_config("fast", **kwargs),
    "fit": lambda: gains.FitOptions(**kwargs),
  }[what]
  with pytest.raises(ValueError, match=message):
    build()


def test_edges_of_the_ranges_are_valid():
  envs_mjx.default_config(
    "lift", beta=0, gamma=0, coupling_weight=1, horizon=1, init_qpos_noise=0, adaptive=False
  )
  envs_mjx.default_config("lift", table_friction=[0.7, 0.7], xyz_bounds=[[0, 0, 0.9], [0, 0, 1]])
  sac_config.get_config(discount=1, tau=1, prefill_env_steps=0, rollout_steps_per_env=None)
  sac_config.get_config(max_grad_norm=None, target_entropy_p=None, entropy_schedule_env_steps=0)


def test_overrides_read_back_from_config_json_make_the_same_frozen_config():
  # config.json gives tuple options back as lists: the config must not depend on that.
  as_tuples = {"table_height": (-0.01, 0.01), "grasp_push_xyz_bounds": ((0, 0, 0.8), (0, 0, 1))}
  as_lists = json.loads(json.dumps(as_tuples))
  a, b = envs_mjx.default_config("lift", **as_tuples), envs_mjx.default_config("lift", **as_lists)
  assert a == b and hash(a) == hash(b)
  assert b.primitives.grasp_push_xyz_bounds == ((0, 0, 0.8), (0, 0, 1))


# ---- the property test: bad values for every option of every verb ----------------------------

TEXT = st.sampled_from(["abc", "", "one", "1,2", "True", "none", "0x10", "1e"])
NON_FINITE = st.sampled_from([math.nan, math.inf, -math.inf])
NUMBER = st.one_of(st.integers(-(10**6), 10**6), st.floats(allow_nan=True, allow_infinity=True))
FLOAT_INT = st.integers(-100, 100).map(float)  # 3.0 is not an int
BAD = {
  "positive_int": st.one_of(st.integers(max_value=0), FLOAT_INT, NON_FINITE, TEXT, st.booleans()),
  "non_negative_int": st.one_of(st.integers(max_value=-1), FLOAT_INT, NON_FINITE, TEXT),
  "seed": st.one_of(st.integers(max_value=-1), st.integers(min_value=v.MAX_SEED + 1), TEXT),
  "finite": st.one_of(NON_FINITE, TEXT, st.booleans()),
  "positive": st.one_of(st.floats(max_value=0), st.integers(max_value=0), NON_FINITE, TEXT),
  "non_negative": st.one_of(
    st.floats(max_value=-1e-9), st.integers(max_value=-1), NON_FINITE, TEXT, st.booleans()
  ),
  "probability": st.one_of(
    st.floats(max_value=-1e-9), st.floats(min_value=1 + 1e-9), NON_FINITE, TEXT
  ),
  "unit_open_closed": st.one_of(
    st.floats(max_value=0), st.floats(min_value=1 + 1e-9), NON_FINITE, TEXT, st.booleans()
  ),
  "bool": st.one_of(st.integers(), st.floats(), TEXT),
  "string": st.one_of(NUMBER, st.booleans()),
  "frame_size": st.one_of(st.integers(max_value=0), st.integers(min_value=8193), TEXT),
}
# Values of any shape, for the composite kinds (lists, pairs, boxes, choices).
ANY = st.recursive(
  st.one_of(NUMBER, st.booleans(), TEXT, st.none()),
  lambda inner: st.lists(inner, max_size=4),
  max_leaves=8,
)


def bad_value(kind: v.Kind) -> st.SearchStrategy:
  tag = kind.tag.removeprefix("optional_")
  if tag in BAD:
    return BAD[tag]
  # Composite kinds: anything the check refuses (None too, unless it is optional).
  return ANY.filter(lambda x: not kind.ok(x))


def _flag_cases(verb, checks, prefix=()):
  return [(verb, "flag", name, kind, prefix) for name, kind in checks.items()]


def _kv_cases(verb, what, checks, prefix=()):
  return [(verb, what, name, kind, prefix) for name, kind in checks.items()]


ENV_CHECKS = {**TASK_CHECKS, **ctrl_config.CHECKS, **prim_library.CHECKS}
ENV_CHECKS = {k: kd for k, kd in ENV_CHECKS.items() if k not in ("controller", "primitives")}


def _verb_checks(module: str) -> dict:
  import importlib

  return importlib.import_module(module).RUN_CHECKS


CASES = (
  _flag_cases("train", TRAIN_CHECKS)
  + _kv_cases("train", "--env", ENV_CHECKS)
  + _kv_cases("train", "--sac", sac_config.CHECKS)
  + _flag_cases("sweep", _verb_checks("impjax.sweep"))
  + _kv_cases("sweep", "--env", {k: ENV_CHECKS[k] for k in ("horizon", "sim_dt", "skills")})
  + _kv_cases("sweep", "--sac", {k: sac_config.CHECKS[k] for k in ("batch_size", "discount")})
  + _flag_cases("reproduce", _verb_checks("impjax.reproduce"))
  + _kv_cases("reproduce", "--env", {k: ENV_CHECKS[k] for k in ("horizon", "k_max", "gamma")})
  + _kv_cases("reproduce", "--sac", {k: sac_config.CHECKS[k] for k in ("tau", "num_chunks")})
  + _flag_cases("bench", _verb_checks("impjax.bench"))
  + _kv_cases("bench", "--env", {k: ENV_CHECKS[k] for k in ("sim_dt", "inverse", "beta")})
  + _flag_cases("render", _verb_checks("impjax.render"))
  + _flag_cases(
    "eval",
    {"episodes": v.POSITIVE_INT, "seed": v.SEED, "epoch": v.NON_NEGATIVE_INT},
    prefix=("some_run",),
  )
  + _flag_cases(
    "fit-gains",
    {"control_dt": v.POSITIVE, "min_disp": v.POSITIVE, "smooth": v.POSITIVE_INT},
    prefix=("demo.npz",),
  )
)
# Names: a bad task/method/preset, a bad sweep grid, a bad batch-size list, a bad output.
NAME_CASES = [
  ("train", ["--task", "lfit"], "unknown task 'lfit'"),
  ("train", ["--method", "mapel"], "unknown method 'mapel'"),
  ("train", ["--preset", "slow"], "unknown SAC preset 'slow'"),
  ("train", ["--env", "betta=1"], "unknown env option 'betta'"),
  ("train", ["--sac", "batch=1"], "unknown SAC option 'batch'"),
  ("train", ["--env", "horizon"], "is not KEY=VALUE"),
  ("train", ["--env", "method=maple"], "use --method"),
  (
    "train",
    ["--env", "coupling_tax=false", "--env", "coupling_tax_weight=0.2"],
    "turns the tax off",
  ),
  ("sweep", ["--beta", "1,x"], "--beta"),
  ("sweep", ["--gamma=-1,2"], "--gamma values must be >= 0"),
  ("sweep", ["--method", "maple"], "no adaptive controller"),
  ("reproduce", ["--tasks", "lift,nope"], "unknown task(s) nope"),
  ("reproduce", ["--methods", "imp-hrl,mapel"], "unknown method 'mapel'"),
  ("bench", ["--num-envs", "1,0"], "--num-envs wants positive batch sizes"),
  ("bench", ["--task", "lfit"], "unknown task 'lfit'"),
  ("render", ["--out", "movie.avi"], "must end in .mp4, .gif, .png"),
  ("render", ["--policy", "nowhere"], "no run folder nowhere"),
  ("render", ["--policy", "r", "--scripted"], "choose --policy or --scripted"),
  ("eval", ["nowhere"], "no run folder nowhere"),
  ("eval", ["nowhere", "--best", "--epoch", "3"], "--best and --epoch each pick"),
  ("fit-gains", ["demo.npz", "--k-range", "5,1"], "expected LO < HI"),
]


class Tripwire(Exception):
  pass


def _tripwire(*args, **kwargs):
  raise Tripwire("validation let a bad value through to envs_mjx.make")


def _call(argv: list[str]) -> tuple[int, str]:
  """`impjax ARGV` in this process: (exit status, stderr)."""
  err, saved_argv = io.StringIO(), sys.argv
  try:
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
      try:
        rc = cli.main(argv)
      except SystemExit as e:  # argparse
        rc = e.code
  finally:
    sys.argv = saved_argv
  return rc, err.getvalue()


def _encode(value) -> str:
  if isinstance(value, str):
    return value
  return json.dumps(value)


@pytest.fixture(scope="module", autouse=True)
def tripwire():
  with pytest.MonkeyPatch.context() as mp:
    mp.setattr(envs_mjx, "make", _tripwire)
    yield


def _assert_refused(argv: list[str], mentions: str) -> None:
  with tempfile.TemporaryDirectory() as tmp:
    cwd = os.getcwd()
    os.chdir(tmp)  # default run folders (runs/...) would land here
    try:
      rc, err = _call(argv)
      left = os.listdir(tmp)
    finally:
      os.chdir(cwd)
  lines = err.strip().splitlines()
  assert rc == 2, (argv, rc, err)
  assert len(lines) == 1 and "Traceback" not in err, (argv, err)
  assert lines[0].startswith(f"impjax {argv[0]}: error: "), (argv, err)
  assert mentions.replace("-", "_") in lines[0].replace("-", "_"), (argv, err)
  # Refused before the env is built (the tripwire) and before a run folder is written; no
  # wall-clock bound: a loaded CI machine took 4.2 s once (speed belongs in benchmarks).
  assert left == [], (argv, left)


def _case_id(case) -> str:
  verb, what, name, _, _ = case
  return f"{verb} {v.flag(name) if what == 'flag' else what + ' ' + name}"


@pytest.mark.parametrize("case", CASES, ids=[_case_id(c) for c in CASES])
@settings(
  max_examples=12,
  deadline=None,  # no wall-clock bound: a loaded machine is slow, not wrong
  suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
)
@given(data=st.data())
def test_bad_values_for_every_option_of_every_verb(case, data):
  verb, what, name, kind, prefix = case
  value = data.draw(bad_value(kind), label="value")
  if what == "flag":
    argv = [verb, *prefix, f"{v.flag(name)}={_encode(value)}"]
  else:
    argv = [verb, *prefix, what, f"{name}={_encode(value)}"]
  # The message names the option ("unknown skill 'x'" for a list of skills).
  _assert_refused(argv, {"skills": "skill"}.get(name, name))


@pytest.mark.parametrize("verb, args, message", NAME_CASES, ids=lambda x: str(x)[:30])
def test_bad_names_and_lists(verb, args, message):
  _assert_refused([verb, *args], message)


def test_divisibility_by_the_device_count(monkeypatch):
  import jax

  monkeypatch.setattr(jax, "device_count", lambda: 4)
  _assert_refused(
    ["train", "--num-envs", "6"], "--num-envs=6 is not divisible by the device count 4"
  )
  _assert_refused(["train", "--sac", "batch_size=510"], "batch_size=510 is not divisible")


def test_time_limit_zero_and_resume_flags_pass_validation(tmp_path):
  # --time-limit 0 is valid (stop after the first epoch): it gets to the tripwire.
  with pytest.raises(Tripwire):
    _call(["train", "--time-limit", "0", "--stop-at-success", "1", "--out", str(tmp_path / "r")])
  assert not (tmp_path / "r").exists()


def test_eval_and_render_on_a_run_without_params(tmp_path):
  from impjax import checkpoint

  run = tmp_path / "run"
  checkpoint.write_config(str(run), {"task": "lift", "method": "imp-hrl", "sac": {}})
  for argv in (["eval", str(run)], ["render", "--policy", str(run)]):
    rc, err = _call(argv)
    assert rc == 2 and "has no saved parameters yet" in err and len(err.strip().splitlines()) == 1
  rc, err = _call(["eval", str(run), "--best"])
  assert rc == 2 and "no best parameters yet" in err
  (run / "config.json").write_text("{not json")
  rc, err = _call(["eval", str(run)])
  assert rc == 2 and "config.json is not valid JSON" in err
  rc, err = _call(["eval", str(tmp_path)])
  assert rc == 2 and "is not a run folder (no config.json)" in err


@pytest.mark.parametrize(
  "argv, message",
  [
    (["train", "--num-envs", "0"], "--num-envs must be a positive integer, got 0"),
    (["train", "--sac", "batch_size=abc"], "batch_size must be a positive integer, got 'abc'"),
    (["sweep", "--env", "horizon=-1"], "horizon must be a positive integer, got -1"),
  ],
)
def test_real_command_line(tmp_path, argv, message):
  out = subprocess.run(
    [sys.executable, "-m", "impjax.cli", *argv],
    capture_output=True,
    text=True,
    timeout=120,
    cwd=tmp_path,
  )
  assert out.returncode == 2
  assert out.stderr.strip().splitlines() == [f"impjax {argv[0]}: error: {message}"]
  assert os.listdir(tmp_path) == []  # (the timeout only guards against a hang)

"""The numpy deployment runtime (impjax/runtime) and ``impjax export``: the runtime imports
neither JAX nor MuJoCo, and it reproduces the JAX policy, primitives, adaptive law and
observations. No MJX program is compiled here (the JAX side runs eagerly or in small jits)."""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
import textwrap

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs_mjx
from impjax import cli, control, export
from impjax.agents import networks as networks_lib
from impjax.primitives import POSITION_PARAM_DIM, PRIMITIVE_NAMES, library
from impjax.runtime import RobotState, Runtime, observation
from impjax.runtime import control as np_control
from impjax.runtime import primitives as np_primitives

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _random_policy(task: str, seed: int = 0):
  """(TaskConfig, networks, policy params) with weights scaled up from the init, so the
  logits and parameters vary across observations (the init's last layer is ~1e-3)."""
  cfg = envs_mjx.default_config(task)
  ids = [PRIMITIVE_NAMES.index(s) for s in cfg.skills]
  nets = networks_lib.make_hybrid_sac_networks(
    observation_size=observation.observation_size(task),
    num_primitives=len(ids),
    param_size=max(POSITION_PARAM_DIM[i] for i in ids) + 4,
    policy_hidden_layer_sizes=(32, 32),
  )
  params = nets.policy_network.init(jax.random.PRNGKey(seed))
  keys = iter(jax.random.split(jax.random.PRNGKey(seed + 1), 16))
  params = jax.tree.map(lambda x: x + 0.5 * jax.random.normal(next(keys), x.shape), params)
  return cfg, nets, params


@pytest.fixture(scope="module", params=["lift", "door"])
def runtime_export(request, tmp_path_factory):
  task = request.param
  cfg, nets, params = _random_policy(task)
  out = str(tmp_path_factory.mktemp(f"export-{task}"))
  export.export_policy(out, task, cfg, params, source={"test": True})
  return task, out, cfg, nets, params


def _objects(task: str, rng: np.random.Generator) -> dict:
  if task == "lift":
    q = rng.normal(size=4)
    return {
      "cube_pos": rng.uniform(-0.1, 0.1, 3) + [0, 0, 0.82],
      "cube_quat": q / np.linalg.norm(q),
    }
  return {
    "handle_pos": rng.uniform(-0.1, 0.1, 3) + [-0.03, -0.03, 1.0],
    "hinge_angle": float(rng.uniform(0, 0.6)),
    "lever_angle": float(rng.uniform(0, 0.8)),
    "door_pos": np.array([0.13, 0.19, 0.8]) + rng.uniform(-0.01, 0.01, 3),
    "door_yaw": float(rng.uniform(-0.25, 0.0)),
  }


def _recorded_states(task: str, n: int, seed: int = 0) -> list[RobotState]:
  """A plausible input sequence (what a robot log would hold), deterministic per seed."""
  rng = np.random.default_rng(seed)
  return [
    RobotState(
      ee_pos=np.array([-0.1, 0.0, 1.0]) + rng.uniform(-0.15, 0.15, 3),
      ee_rot=np_control.yaw_rotation(float(rng.uniform(-1.5, 1.5))),
      gripper_width=float(rng.uniform(0.0, 0.08)),
      energy=float(rng.uniform(0.0, 3.0)),
      objects=_objects(task, rng),
      table_z=0.8 + float(rng.uniform(-0.02, 0.02)),
    )
    for _ in range(n)
  ]


# ---- the format and the import boundary ---------------------------------------------------------


def test_export_writes_versioned_format(runtime_export):
  task, out, cfg, _, _ = runtime_export
  meta = json.load(open(os.path.join(out, "meta.json")))
  assert meta["format_version"] == 1 and meta["task"] == task
  assert meta["skills"] == list(cfg.skills)
  assert meta["controller"]["beta"] == cfg.controller.beta
  assert meta["timing"]["control_dt"] == cfg.control_dt
  assert sum(n for _, n in meta["observation"]["layout"]) == meta["observation"]["size"]
  with np.load(os.path.join(out, "policy.npz")) as z:
    assert {"task/kernel_0", "param/kernel_2"} <= set(z.files)


def test_runtime_runs_the_primitives_in_their_training_frame(runtime_export):
  """The export says the frame; the runtime's origin is the table's offset from the nominal
  0.80 m in the "table" frame, none in the "world" frame (exports from before the key)."""
  task, out, cfg, _, _ = runtime_export
  meta = json.load(open(os.path.join(out, "meta.json")))
  assert meta["primitive_frame"] == cfg.primitive_frame == "table"
  assert meta["nominal_table_z"] == 0.8
  rt = Runtime.load(out)
  state = _recorded_states(task, 1)[0]
  state = dataclasses.replace(state, table_z=0.815)
  np.testing.assert_allclose(rt.primitive_origin(state), [0.0, 0.0, 0.015], atol=1e-12)
  del rt.meta["primitive_frame"]
  np.testing.assert_array_equal(rt.primitive_origin(state), np.zeros(3))


BLOCKED_RUN = textwrap.dedent(
  """
  import importlib.abc, json, sys
  import numpy as np

  class Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
      if name.split(".")[0] in ("jax", "jaxlib", "mujoco", "flax", "orbax"):
        raise ImportError(f"blocked: {name}")
      return None

  sys.meta_path.insert(0, Block())
  from impjax.runtime import RobotState, Runtime

  rt = Runtime.load(sys.argv[1])
  log = np.load(sys.argv[2], allow_pickle=False)
  names = [k[4:] for k in log.files if k.startswith("obj_")]
  out = []
  for i in range(log["ee_pos"].shape[0]):
    objects = {n: log["obj_" + n][i] for n in names}
    s = RobotState(ee_pos=log["ee_pos"][i], ee_rot=log["ee_rot"][i], gripper_width=float(
      log["width"][i]), energy=float(log["energy"][i]), objects=objects, table_z=float(
      log["table_z"][i]))
    c = rt.step(s)
    out.append([*c.setpoint_pos, c.setpoint_yaw, *c.stiffness, c.gripper, c.primitive_index])
  bad = [m for m in ("jax", "mujoco", "flax") if m in sys.modules]
  print(json.dumps({"bad": bad, "out": out}))
  """
)


def _save_log(path: str, states: list[RobotState]) -> None:
  arrays = {
    "ee_pos": np.stack([s.ee_pos for s in states]),
    "ee_rot": np.stack([s.ee_rot for s in states]),
    "width": np.array([s.gripper_width for s in states]),
    "energy": np.array([s.energy for s in states]),
    "table_z": np.array([s.table_z for s in states]),
  }
  for name in states[0].objects:
    arrays["obj_" + name] = np.stack([np.asarray(s.objects[name]) for s in states])
  np.savez(path, **arrays)


def test_runtime_runs_without_jax_and_mujoco(runtime_export, tmp_path):
  """The runtime package imports no JAX/MuJoCo, and on a recorded input log gives the same
  commands as in this (JAX-loaded) process."""
  task, out, *_ = runtime_export
  states = _recorded_states(task, 12)
  log = str(tmp_path / "log.npz")
  _save_log(log, states)
  env = dict(os.environ, PYTHONPATH=ROOT)
  res = subprocess.run(
    [sys.executable, "-c", BLOCKED_RUN, out, log], capture_output=True, text=True, env=env
  )
  assert res.returncode == 0, res.stderr
  got = json.loads(res.stdout)
  assert got["bad"] == []
  rt = Runtime.load(out)
  want = []
  for s in states:
    c = rt.step(s)
    want.append([*c.setpoint_pos, c.setpoint_yaw, *c.stiffness, c.gripper, c.primitive_index])
  np.testing.assert_allclose(np.array(got["out"]), np.array(want), atol=1e-12)


# ---- equality with the JAX side -----------------------------------------------------------------


def test_policy_matches_jax_deterministic_policy(runtime_export):
  task, out, _, nets, params = runtime_export
  rt = Runtime.load(out)
  rng = np.random.default_rng(1)
  obs = np.stack([rt.observation(s) for s in _recorded_states(task, 256, seed=3)])
  obs = obs + rng.normal(scale=0.3, size=obs.shape).astype(np.float32)  # cover more of the input
  inference = networks_lib.make_inference_fn(nets)
  want = np.asarray(inference(params, jnp.asarray(obs), jax.random.PRNGKey(0), True))
  got = np.stack([rt.policy.action(o) for o in obs])
  diff = float(np.max(np.abs(got - want)))
  print(f"{task}: policy max abs diff {diff:.2e} over {len(obs)} observations")
  assert diff < 1e-5
  # Not a degenerate policy: several primitives are chosen.
  assert len(set(np.argmax(want[:, : nets.num_primitives], -1))) > 1


def test_adaptive_law_and_interpolation_match_jax():
  rng = np.random.default_rng(0)
  k = rng.uniform(10, 300, (64, 4))
  err = rng.normal(scale=0.05, size=(64, 4))
  energy = rng.uniform(0, 5, 64)
  kw = dict(beta=1000.0, gamma=10.0, dt=0.1, k_min=10.0, k_max=300.0)
  want = np.asarray(control.adaptive_stiffness_step(jnp.asarray(k), jnp.asarray(err), energy, **kw))
  np.testing.assert_allclose(
    np_control.adaptive_stiffness_step(k, err, energy, **kw), want, atol=1e-4
  )
  sp, wp = rng.normal(size=(64, 3)), rng.normal(scale=0.1, size=(64, 3))
  want = np.asarray(control.interpolate_setpoint(jnp.asarray(sp), jnp.asarray(sp + wp), 0.08))
  np.testing.assert_allclose(np_control.interpolate_setpoint(sp, sp + wp, 0.08), want, atol=1e-6)
  tau, qd = rng.normal(size=7) * 20, rng.normal(size=7)
  want = float(control.consumed_energy(jnp.asarray(tau), jnp.asarray(qd), 0.005))
  assert abs(np_control.consumed_energy(tau, qd, 0.005) - want) < 1e-5


def test_runtime_stiffness_trajectory_matches_jax_law(runtime_export):
  """Over a run of control steps the runtime's K follows the env's law: K0 from the new
  primitive's parameters (``initial_stiffness``) where one is latched, else
  ``adaptive_stiffness_step`` (JAX) with the same errors and energies (the given states')."""
  task, out, cfg, *_ = runtime_export
  rt = Runtime.load(out)
  c = cfg.controller
  k = setpoint = sp_yaw = None
  compared = 0
  for s in _recorded_states(task, 16, seed=5):
    cmd = rt.step(s)
    if cmd.new_primitive:
      offset = POSITION_PARAM_DIM[PRIMITIVE_NAMES.index(cmd.primitive)]
      raw = np.concatenate([cmd.params, np.zeros(4)])[offset : offset + 4]
      k = c.k_min + (c.k_max - c.k_min) * (raw + 1) / 2
    else:
      yaw = np_control.yaw_of(s.ee_rot)
      err = np.concatenate(
        [setpoint - s.ee_pos, [np.arctan2(np.sin(sp_yaw - yaw), np.cos(sp_yaw - yaw))]]
      )
      k = np.asarray(
        control.adaptive_stiffness_step(
          jnp.asarray(k, jnp.float32),
          jnp.asarray(err, jnp.float32),
          s.energy,
          beta=c.beta,
          gamma=c.gamma,
          dt=cfg.control_dt,
          k_min=c.k_min,
          k_max=c.k_max,
        )
      )
      compared += 1
    np.testing.assert_allclose(cmd.stiffness, k, atol=1e-3)
    np.testing.assert_allclose(cmd.damping_6d, 2 * c.damping_ratio * np.sqrt(cmd.stiffness_6d))
    setpoint, sp_yaw = cmd.setpoint_pos, cmd.setpoint_yaw
  assert compared >= 5


def _random_prim_states(rng, cfg, n):
  out = []
  for _ in range(n):
    pid = int(rng.integers(0, 7))
    params = rng.uniform(-1.1, 1.1, 10)
    start = rng.uniform([-0.3, -0.3, 0.8], [0.15, 0.3, 1.15])
    out.append(
      np_primitives.PrimitiveState(
        pid,
        params,
        start,
        float(rng.uniform(-2, 2)),
        int(rng.integers(0, 20)),
        int(rng.integers(0, 2) * rng.integers(1, 6)),
        0,
      )
    )
  return out


@pytest.mark.parametrize("task", ["lift", "door"])
def test_primitive_state_machines_match_jax(task):
  """Waypoint, yaw, gripper, done and the next state, for random states of all 7 primitives
  (positions near the goals so the staged phases and sticky phases are all reached)."""
  cfg = envs_mjx.default_config(task).primitives
  meta_cfg = dataclasses.asdict(cfg)
  rng = np.random.default_rng(2)
  states = _random_prim_states(rng, cfg, 400)
  pos, yaw = [], []
  for s in states:  # half the positions at the goal (+- a threshold), half anywhere
    goal = np_primitives._unnormalize(
      s.params[:3], cfg.grasp_push_xyz_bounds if s.prim_id in (3, 4) else cfg.xyz_bounds
    )
    near = goal + rng.normal(scale=0.015, size=3)
    if rng.uniform() < 0.3:
      near[2] = cfg.lift_height + rng.normal(scale=0.01)
    pos.append(near if rng.uniform() < 0.6 else rng.uniform([-0.3, -0.3, 0.8], [0.15, 0.3, 1.15]))
    yaw.append(float(np.clip(s.params[3], -1, 1) * cfg.yaw_range + rng.normal(scale=0.2)))
  jstate = library.PrimitiveState(
    prim_id=jnp.array([s.prim_id for s in states], jnp.int32),
    params=jnp.asarray(np.stack([s.params for s in states]), jnp.float32),
    start_pos=jnp.asarray(np.stack([s.start_pos for s in states]), jnp.float32),
    start_yaw=jnp.asarray([s.start_yaw for s in states], jnp.float32),
    calls=jnp.array([s.calls for s in states], jnp.int32),
    sticky=jnp.array([s.sticky for s in states], jnp.int32),
    phase=jnp.zeros(len(states), jnp.int32),
  )
  fn = jax.jit(jax.vmap(lambda st, p, y: library.primitive_command(st, p, y, cfg)))
  jcmd, jnew = fn(jstate, jnp.asarray(np.stack(pos), jnp.float32), jnp.asarray(yaw, jnp.float32))
  for i, s in enumerate(states):
    cmd, new = np_primitives.primitive_command(s, pos[i], yaw[i], meta_cfg)
    where = f"case {i}: {PRIMITIVE_NAMES[s.prim_id]}"
    np.testing.assert_allclose(cmd.waypoint, jcmd.waypoint[i], atol=1e-5, err_msg=where)
    assert abs(cmd.yaw - float(jcmd.yaw[i])) < 1e-5, where
    assert cmd.gripper == float(jcmd.gripper[i]), where
    assert cmd.done == bool(jcmd.done[i]), where
    assert (new.calls, new.sticky, new.phase) == (
      int(jnew.calls[i]),
      int(jnew.sticky[i]),
      int(jnew.phase[i]),
    ), where


@pytest.fixture(scope="module")
def runtime_envs():
  """The Lift and Door envs (built, never stepped: no MJX compile)."""
  return {task: envs_mjx.make(task) for task in ("lift", "door")}


@pytest.mark.parametrize("task", ["lift", "door"])
def test_observation_matches_env_obs(task, runtime_envs, runtime_export):
  """The runtime's observation equals the env's ``_obs`` on the same MuJoCo state (C data,
  read eagerly through ``mjx.put_data``), with the state given as a robot would give it."""
  import mujoco
  from mujoco import mjx

  if runtime_export[0] != task:
    pytest.skip("one export per task")
  env = runtime_envs[task]
  rt = Runtime.load(runtime_export[1])
  m = env.mj_model
  rng = np.random.default_rng(4)
  for _ in range(3):
    d = mujoco.MjData(m)
    d.qpos[:] = m.qpos0
    d.qpos[env._arm_qpos] = np.asarray(env_home()) + rng.uniform(-0.2, 0.2, 7)
    d.qpos[env._finger_qpos] = rng.uniform(0.0, 0.04, len(env._finger_qpos))
    if task == "door":
      d.qpos[env._hinge_q], d.qpos[env._handle_q] = rng.uniform(0, 0.5), rng.uniform(0, 0.6)
    mujoco.mj_forward(m, d)
    k = rng.uniform(10, 300, 4)
    info = {"stiffness": jnp.asarray(k), "gripper_closed": jnp.asarray(1.0), "table_z": 0.8}
    objects = {}
    if task == "lift":
      cube = env._cube_body
      objects = {"cube_pos": d.xpos[cube].copy(), "cube_quat": d.xquat[cube].copy()}
    else:
      door = m.body("door")
      info.update(
        door_pos=jnp.asarray(door.pos),
        door_yaw=jnp.asarray(2 * np.arctan2(door.quat[3], door.quat[0])),
      )
      objects = {
        "handle_pos": d.site_xpos[env._grip_site].copy(),
        "hinge_angle": float(d.qpos[env._hinge_q]),
        "lever_angle": float(d.qpos[env._handle_q]),
        "door_pos": np.asarray(door.pos),
        "door_yaw": float(info["door_yaw"]),
      }
    want = np.asarray(env._obs(mjx.put_data(m, d), info))
    rt.reset()
    rt.stiffness, rt.gripper_closed = k, 1.0
    state = RobotState(
      ee_pos=d.site_xpos[env._site].copy(),
      ee_rot=d.site_xmat[env._site].reshape(3, 3).copy(),
      gripper_width=float(np.sum(d.qpos[env._finger_qpos])),
      objects=objects,
      table_z=0.8,
    )
    np.testing.assert_allclose(rt.observation(state), want, atol=1e-5)


def env_home():
  from envs_mjx.panda import HOME_QPOS

  return HOME_QPOS


# ---- the CLI verb -------------------------------------------------------------------------------


def test_export_cli_errors_are_one_line(tmp_path, capsys):
  assert cli.main(["export", str(tmp_path / "nope"), "--out", str(tmp_path / "o")]) == 2
  assert "no run folder" in capsys.readouterr().err
  (tmp_path / "run").mkdir()
  assert cli.main(["export", str(tmp_path / "run"), "--out", str(tmp_path / "o")]) == 2
  assert "not a run folder" in capsys.readouterr().err
  (tmp_path / "run" / "config.json").write_text(
    json.dumps({"task": "lift", "method": "imp-hrl", "sac": {}})
  )
  assert cli.main(["export", str(tmp_path / "run"), "--out", str(tmp_path / "o")]) == 2
  err = capsys.readouterr().err
  assert "no saved parameters" in err and len(err.strip().splitlines()) == 1
  assert cli.main(["export", str(tmp_path / "run"), "--out", str(tmp_path / "o"), "--best"]) == 2
  assert "no best parameters" in capsys.readouterr().err


def test_export_run_roundtrip(tmp_path, runtime_envs):
  """A run folder with saved parameters exports, and the export acts as its params do."""
  from impjax import checkpoint
  from impjax.agents import config as sac_config
  from impjax.agents import train as sac_train

  run = str(tmp_path / "run")
  sac = sac_config.SACConfig(policy_hidden_layer_sizes=(16, 16), q_hidden_layer_sizes=(16, 16))
  checkpoint.write_config(
    run, {"task": "lift", "method": "imp-hrl", "sac": dataclasses.asdict(sac), "seed": 0}
  )
  nets = sac_train.make_networks(runtime_envs["lift"], sac)
  params = sac_train.init_learner(nets, sac, jax.random.PRNGKey(3), None).agent_params()
  checkpoint.save_tree(run, "params", 7, params)
  out = str(tmp_path / "export")
  assert cli.main(["export", run, "--out", out]) == 0
  rt = Runtime.load(out)
  assert rt.meta["source"]["params_epoch"] == 7
  obs = rt.observation(_recorded_states("lift", 1)[0])
  want = networks_lib.make_inference_fn(nets)(params.policy, jnp.asarray(obs), None, True)
  np.testing.assert_allclose(rt.policy.action(obs), np.asarray(want), atol=1e-5)

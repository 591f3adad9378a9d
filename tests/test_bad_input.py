"""Bad input gives clear errors (or counted clipping), and physics blow-ups are contained."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs_mjx
from impjax.methods import get_method


def test_unknown_task_lists_valid_names():
  with pytest.raises(ValueError, match="valid tasks: .*lift"):
    envs_mjx.make("lfit")
  assert "lift" in envs_mjx.names()


def test_toy_env_is_registered_but_not_a_paper_task():
  from envs_mjx.toy import ToyPrimitiveEnv

  assert envs_mjx.make("toy", horizon=4) == ToyPrimitiveEnv(horizon=4)
  assert "toy" not in envs_mjx.names()


def test_unknown_option_and_method():
  with pytest.raises(ValueError, match="unknown env option 'betta'"):
    envs_mjx.make("lift", betta=1.0)
  with pytest.raises(ValueError, match="valid methods: imp-hrl, maple"):
    get_method("mapel")
  with pytest.raises(ValueError, match="unknown method"):
    envs_mjx.make("lift", method="nope")


def test_unstable_config_is_refused():
  with pytest.raises(ValueError, match="unstable"):
    envs_mjx.make("lift", k_max=1e6)
  with pytest.raises(ValueError, match="whole multiple"):
    envs_mjx.make("lift", control_dt=0.0123)


@pytest.fixture(scope="module")
def lift():
  env = envs_mjx.make("lift")
  return env, jax.jit(env.reset), jax.jit(env.control_step)


def test_wrong_action_shape(lift):
  env, reset, control_step = lift
  state = reset(jax.random.PRNGKey(0))
  with pytest.raises(ValueError, match=f"expected \\(..., {env.action_size}\\)"):
    control_step(state, jnp.zeros(env.action_size + 1))


def test_out_of_range_parameters_are_clipped_and_counted(lift):
  env, reset, control_step = lift
  state = reset(jax.random.PRNGKey(0))
  action = np.zeros(env.action_size, np.float32)
  action[env.primitive_names.index("reach")] = 1.0
  action[env.num_primitives : env.num_primitives + 3] = [3.0, -2.0, 0.5]
  state = control_step(state, jnp.asarray(action))
  assert float(state.metrics["clipped_params"]) == 2.0
  params = np.asarray(state.info["prim"].params)
  np.testing.assert_allclose(params[:3], [1.0, -1.0, 0.5])


def test_nan_physics_is_caught_per_env(lift):
  env, reset, control_step = lift
  state = reset(jax.random.PRNGKey(0))
  bad = state.replace(data=state.data.replace(qvel=state.data.qvel.at[0].set(jnp.nan)))
  out = control_step(bad, jnp.zeros(env.action_size))
  assert float(out.metrics["unstable"]) == 1.0
  assert float(out.done) == 1.0
  assert not bool(out.info["transition_valid"])
  assert np.all(np.isfinite(np.asarray(out.obs)))
  assert float(out.reward) == 0.0
  # A healthy env in the same batch is unaffected.
  good = control_step(state, jnp.zeros(env.action_size))
  assert float(good.metrics["unstable"]) == 0.0 and float(good.done) == 0.0


def test_cpu_learning_refuses_seed_with_resume(tmp_path, capsys):
  from experiments import cpu_learning

  with pytest.raises(SystemExit) as e:
    cpu_learning.main(["--resume", "--seed", "1", "--out", str(tmp_path)])
  assert e.value.code == 2
  assert "--resume continues the run in --out with its seed" in capsys.readouterr().err

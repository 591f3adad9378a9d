"""A toy env dressed as a task, so `impjax train` runs in seconds (fault tests).

Run as a script it is `impjax ...` with `envs_mjx.make` returning the toy env; the task's
config is still built and checked (``--task lift``), only the env is swapped.
"""

from __future__ import annotations

import dataclasses
import sys
import types

from envs_mjx import toy as toy_env
from impjax.agents import config

# The in-process toy runs' SAC (reproduce and sweep tests): 16-wide networks, epochs of 4
# control steps with 4 SGD steps, so a toy epoch compiles and runs in seconds.
TINY_SAC = config.fast().replace(
  policy_hidden_layer_sizes=(16,),
  q_hidden_layer_sizes=(16,),
  batch_size=32,
  replay_capacity=1024,
  rollout_steps_per_env=4,
  updates_per_epoch=4,
  num_chunks=2,
  prefill_env_steps=64,
  entropy_schedule_env_steps=128,
)

# Tiny networks and epochs: an epoch is 4 control steps of 16 envs (64 env steps).
SAC = [
  "policy_hidden_layer_sizes=[32,32]",
  "q_hidden_layer_sizes=[32,32]",
  "batch_size=64",
  "replay_capacity=4096",
  "rollout_steps_per_env=4",
  "updates_per_epoch=8",
  "num_chunks=2",
  "prefill_env_steps=256",
  "entropy_schedule_env_steps=128",
]
NUM_ENVS = 16
PREFILL = 256
EPOCH_STEPS = 64


def train_argv(out: str, epochs: int, eval_every: int = 1) -> list[str]:
  argv = ["train", "--task", "lift", "--out", out, "--no-progress", "--num-envs", str(NUM_ENVS)]
  argv += ["--eval-envs", "16", "--eval-every", str(eval_every)]
  argv += ["--env-steps", str(PREFILL + epochs * EPOCH_STEPS)]
  for kv in SAC:
    argv += ["--sac", kv]
  return argv


@dataclasses.dataclass(frozen=True)
class ToyTask(toy_env.ToyPrimitiveEnv):
  @property
  def primitive_names(self) -> tuple[str, ...]:  # what `impjax eval` prints sequences with
    return tuple(f"p{k}" for k in range(self.num_primitives))

  @property
  def config(self):
    return types.SimpleNamespace(
      horizon=self.horizon, primitives=types.SimpleNamespace(max_calls=self.durations)
    )


def install() -> None:
  import envs_mjx

  envs_mjx.make = lambda *args, **kwargs: ToyTask()


if __name__ == "__main__":
  install()
  from impjax import cli

  sys.exit(cli.main(sys.argv[1:]))

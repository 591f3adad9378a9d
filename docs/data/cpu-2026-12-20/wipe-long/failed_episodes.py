"""Where a Wipe run's failed episodes end: stages reached and whether their time ran out.

``python failed_episodes.py RUN [EPISODES]`` (from the repository root or here) evaluates the
run's latest params on fresh episodes with the deterministic policy, as ``impjax eval`` does,
and prints, for the failed episodes, how many reached each stage, and the episode lengths.
"""

import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.abspath(os.path.join(HERE, "..", "..", "..", "..")))

import jax  # noqa: E402
import numpy as np  # noqa: E402

from impjax import checkpoint  # noqa: E402
from impjax.agents import acting  # noqa: E402


def main(run_dir: str, episodes: int = 40) -> None:
  env, networks, params, step, _ = checkpoint.load_params(run_dir, "params")
  evaluator = acting.make_evaluator(
    env, networks, num_envs=episodes, num_control_steps=env.episode_control_steps
  )
  out = jax.device_get(evaluator(params.policy, jax.random.PRNGKey(12345)))
  success = np.asarray(out["success"]) > 0.5
  failed = ~success
  length = np.asarray(out["episode_length"])
  horizon = env.config.horizon
  print(f"{run_dir} (params of epoch {step}): {success.sum()} of {episodes} succeeded")
  # Wipe's episodes run to the horizon whatever happens (as robosuite's): a run evaluated again
  # with a longer horizon (its config.json's env_overrides) tells whether time is what fails.
  print(f"failed: {failed.sum()} (horizon {horizon} low-level steps)")
  for name, reached in out["stages"].items():
    reached = np.asarray(reached)
    print(
      f"  {name:14s} all {reached.mean():.2f}  failed {reached[failed].sum()} of {failed.sum()}"
    )
  for label, mask in (("failed", failed), ("succeeded", success)):
    quantiles = np.percentile(length[mask], [0, 50, 100]) if mask.any() else "-"
    print(f"episode length (min, median, max), {label}: {quantiles}")


if __name__ == "__main__":
  main(sys.argv[1], int(sys.argv[2]) if len(sys.argv) > 2 else 40)

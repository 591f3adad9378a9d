"""``impjax bench --learner``: how fast the hybrid SAC learner turns samples into SGD steps.

Two kinds of rows, beside the physics rows of ``impjax bench`` in the same JSON
(``{"device", "rows": [...]}``, the SPEC's keys kept, null where they do not apply):

- ``backend: "learner"``: `make_sgd_step` alone, ``--sgd-steps`` steps in one jitted
  ``lax.scan`` on random transitions of the task's sizes (observation, primitives, parameters
  from the env, built without compiling any physics), for every ``--widths`` x
  ``--batch-sizes`` (both networks ``width`` x 2 layers; the preset's other settings, e.g. its
  LayerNorm critics): ``sgd_steps_per_s`` and ``samples_per_s`` (= steps/s x batch). A batch
  that does not fit is recorded as ``"error": "out of memory"`` and larger ones are skipped.
- ``backend: "train"``: end-to-end `impjax.agents.train.train` at each ``--num-envs``: a short
  prefill, ``--train-epochs`` epochs with the ``--preset`` (and ``--sac`` overrides); the first
  epoch (compilation) is excluded, the median of the others gives ``env_steps_per_s``,
  ``sgd_steps_per_s`` and ``samples_per_s`` inside training.

``--task toy`` uses the physics-free `ToyPrimitiveEnv` (tests, quick checks).

``impjax bench --learner --task lift --batch-sizes 512,8192,32768 --widths 256,1024
--num-envs 2048 --json out/learner.json``
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from collections.abc import Sequence
from typing import Any

from impjax import bench

DEFAULT_BATCH_SIZES = "512,1024,2048,4096,8192,16384,32768"
DEFAULT_WIDTHS = "256,512,1024"


def add_arguments(parser: argparse.ArgumentParser) -> None:
  """The learner mode's flags (``impjax bench`` adds them to its own)."""
  parser.add_argument(
    "--learner",
    action="store_true",
    help="learner mode (impjax.bench_learner): SGD steps/s and samples/s over "
    "--batch-sizes x --widths on random transitions of --task's sizes, and end-to-end "
    "training env steps/s at each --num-envs (default: none) with --preset; '--task toy' "
    "for the physics-free toy env",
  )
  parser.add_argument(
    "--batch-sizes",
    default=None,
    help=f"learner: SGD batch sizes (default {DEFAULT_BATCH_SIZES}; 'none': training rows only)",
  )
  parser.add_argument(
    "--widths", default=None, help=f"learner: hidden widths, 2 layers (default {DEFAULT_WIDTHS})"
  )
  parser.add_argument(
    "--preset", default="massive", help="learner: SAC preset for both measurements (massive)"
  )
  parser.add_argument(
    "--sac",
    action="append",
    default=[],
    metavar="KEY=VALUE",
    help="learner: SAC override (repeatable), as impjax train's",
  )
  parser.add_argument(
    "--train-epochs", type=int, default=4, help="learner: epochs per training row (first excluded)"
  )


def make_env(task: str, overrides: dict[str, Any]) -> Any:
  """The task's env (physics built, not compiled), or the toy env for ``toy``."""
  if task == "toy":
    from envs_mjx.toy import ToyPrimitiveEnv

    return ToyPrimitiveEnv(**overrides)
  import envs_mjx

  return envs_mjx.make(task, **overrides)


def random_transitions(env: Any, batch: int, seed: int) -> Any:
  """A batch of random transitions of `env`'s sizes (uniform actions, normal obs/rewards)."""
  import jax
  import jax.numpy as jnp

  from impjax.agents.types import Transition

  k_o, k_a, k_r, k_n = jax.random.split(jax.random.PRNGKey(seed), 4)
  obs = env.observation_size
  return Transition(
    obs=jax.random.normal(k_o, (batch, obs)),
    action=jax.random.uniform(k_a, (batch, env.action_size), minval=-1.0, maxval=1.0),
    reward=jax.random.normal(k_r, (batch,)),
    next_obs=jax.random.normal(k_n, (batch, obs)),
    discount=jnp.ones((batch,)),
  )


def bench_sgd(env: Any, cfg: Any, sgd_steps: int, args: argparse.Namespace) -> dict[str, Any]:
  """SGD steps/s of `make_sgd_step` with `cfg` (its batch size and widths) on `env`'s sizes."""
  import jax
  import jax.numpy as jnp

  from impjax.agents import train as sac_train

  networks = sac_train.make_networks(env, cfg)
  sgd = sac_train.make_sgd_step(networks, cfg, axis_name=None)
  learner = sac_train.init_learner(networks, cfg, jax.random.PRNGKey(args.seed + 3))
  transitions = random_transitions(env, cfg.batch_size, args.seed + 5)

  def updates(learner, transitions, key):
    def body(learner, k):
      return sgd(learner, transitions, k, jnp.int32(100))[0], None

    return jax.lax.scan(body, learner, jax.random.split(key, sgd_steps))[0]

  key = jax.random.PRNGKey(args.seed + 4)
  exe, compile_s = bench.compile_timed(updates, learner, transitions, key)
  if not bench._memory_fits(exe):
    raise bench.OutOfMemory(f"SGD step at batch {cfg.batch_size} does not fit in memory")
  sec, reps = bench.time_call(lambda: exe(learner, transitions, key), args.repeats, args.budget_s)
  steps_per_s = sgd_steps / sec
  return {
    "sgd_steps_per_s": steps_per_s,
    "samples_per_s": steps_per_s * cfg.batch_size,
    "sgd_steps": sgd_steps,
    "compile_s": compile_s,
    "repeats": reps,
  }


def bench_train(env: Any, cfg: Any, n: int, epochs: int, seed: int) -> dict[str, Any]:
  """End-to-end training env steps/s at `n` envs with `cfg` (first epoch excluded)."""
  from impjax.agents import train as sac_train

  if epochs < 2:
    raise SystemExit("impjax bench: --train-epochs must be at least 2 (the first compiles)")
  # A short prefill: it is not what is timed. The replay must hold a control step of all envs.
  cfg = cfg.replace(prefill_env_steps=2 * n, replay_capacity=max(cfg.replay_capacity, 4 * n))
  times: list[float] = []
  with bench.timing_lock():
    t = time.perf_counter()
    sac_train.train(
      env,
      cfg,
      num_envs=n,
      seed=seed,
      num_epochs=epochs,
      progress_fn=lambda steps, m: times.append(float(m["training/epoch_time"])),
    )
    total_s = time.perf_counter() - t
  steps = cfg.rollout_steps(n) * n
  updates = cfg.updates_per_chunk() * cfg.num_chunks
  epoch_s = statistics.median(times[1:])
  return {
    "env_steps_per_s": steps / epoch_s,
    "training_env_steps_per_s": steps / epoch_s,  # the name `impjax bench --train-envs` uses
    "sgd_steps_per_s": updates / epoch_s,
    "samples_per_s": updates * cfg.batch_size / epoch_s,
    "epoch_s": epoch_s,
    "env_steps_per_epoch": steps,
    "updates_per_epoch": updates,
    "batch_size": cfg.batch_size,
    "width": max(cfg.q_hidden_layer_sizes),
    "first_epoch_s": times[0],
    "total_s": total_s,
  }


def print_tables(rows: Sequence[dict[str, Any]], file: Any = None) -> None:
  """SGD steps/s and samples/s per (width, batch); then the training rows."""
  file = file or sys.stdout
  learner = [r for r in rows if r["backend"] == "learner"]
  train = [r for r in rows if r["backend"] == "train"]

  def table(head: list[str], lines: list[list[str]]) -> None:
    lines = [head, *lines]
    widths = [max(len(line[i]) for line in lines) for i in range(len(head))]
    for i, line in enumerate(lines):
      print("  ".join(c.rjust(w) for c, w in zip(line, widths, strict=True)), file=file)
      if i == 0:
        print("  ".join("-" * w for w in widths), file=file)

  fmt = bench._fmt
  if learner:
    print(f"\nSGD step alone ({learner[0].get('preset')} preset, random transitions):", file=file)
    table(
      ["task", "width", "batch", "SGD steps/s", "samples/s", "compile s"],
      [
        [r["task"], str(r["width"]), str(r["batch_size"])]
        + (
          [r["error"], "-", "-"]
          if "error" in r
          else [fmt(r["sgd_steps_per_s"]), fmt(r["samples_per_s"]), f"{r['compile_s']:.1f}"]
        )
        for r in learner
      ],
    )
  if train:
    print(f"\nend-to-end training ({train[0].get('preset')} preset):", file=file)
    table(
      ["task", "envs", "env steps/s", "SGD steps/s", "samples/s", "epoch s", "first epoch s"],
      [
        [r["task"], str(r["num_envs"])]
        + (
          [r["error"], "-", "-", "-", "-"]
          if "error" in r
          else [
            fmt(r["env_steps_per_s"]),
            fmt(r["sgd_steps_per_s"]),
            fmt(r["samples_per_s"]),
            f"{r['epoch_s']:.3f}",
            f"{r['first_epoch_s']:.1f}",
          ]
        )
        for r in train
      ],
    )


def plot(rows: Sequence[dict[str, Any]], path: Any, device: str) -> None:
  """Samples/s of the SGD step against batch size, one line per width."""
  import matplotlib

  matplotlib.use("Agg")
  import matplotlib.pyplot as plt

  fig, ax = plt.subplots(figsize=(4.5, 3.4))
  learner = [r for r in rows if r["backend"] == "learner" and r.get("samples_per_s")]
  for w in sorted({r["width"] for r in learner}):
    pts = sorted((r["batch_size"], r["samples_per_s"]) for r in learner if r["width"] == w)
    ax.loglog(*zip(*pts, strict=True), "o-", label=f"{w} wide")
  ax.set_xlabel("batch size")
  ax.set_ylabel("SGD samples / s")
  ax.grid(True, which="both", alpha=0.3)
  if learner:
    ax.legend(fontsize=7)
  fig.suptitle(device, fontsize=7)
  fig.tight_layout()
  path.parent.mkdir(parents=True, exist_ok=True)
  fig.savefig(path, dpi=120)
  plt.close(fig)


def run(args: argparse.Namespace) -> int:
  from impjax.agents import config as sac_config
  from impjax.cli_args import parse_overrides

  try:
    overrides = parse_overrides(args.env, "env")
    sac_overrides = parse_overrides(args.sac, "SAC")
    base = sac_config.get_config(args.preset, **sac_overrides)
    env = make_env(args.task, overrides)
  except (ValueError, TypeError) as e:
    raise SystemExit(f"impjax bench: {e}") from None
  batch_sizes = bench._size_list(args.batch_sizes or DEFAULT_BATCH_SIZES, [], "--batch-sizes")
  widths = bench._size_list(args.widths or DEFAULT_WIDTHS, [], "--widths")
  train_envs = bench._size_list(args.num_envs, [], "--num-envs")
  device = bench.device_description()
  print(f"device: {device}")
  print(
    f"task {args.task}: observation {env.observation_size}, {env.num_primitives} primitives, "
    f"{env.max_param_dim} parameters; preset {args.preset} {sac_overrides or ''}"
  )
  common = {"preset": args.preset, "q_layer_norm": base.q_layer_norm}
  rows: list[dict[str, Any]] = []
  for w in widths:
    for b in sorted(batch_sizes):
      cfg = base.replace(
        batch_size=b, policy_hidden_layer_sizes=(w, w), q_hidden_layer_sizes=(w, w)
      )
      print(f"SGD step: width {w}, batch {b}", file=sys.stderr, flush=True)
      try:
        r = bench_sgd(env, cfg, args.sgd_steps, args)
      except Exception as e:
        if not bench._is_oom(e):
          raise
        rows.append(bench._row(args.task, "learner", None, batch_size=b, width=w,
                               error="out of memory", **common))  # fmt: skip
        break  # larger batches of this width will not fit either
      rows.append(bench._row(args.task, "learner", None, batch_size=b, width=w, **common, **r))
      bench.save_json(args.json, device, overrides, rows, complete=False)
  for n in train_envs:
    print(f"training: {n} envs, {args.train_epochs} epochs", file=sys.stderr, flush=True)
    try:
      r = bench_train(env, base, n, args.train_epochs, args.seed)
    except Exception as e:
      if not bench._is_oom(e):
        raise
      rows.append(bench._row(args.task, "train", n, error="out of memory", **common))
      break
    rows.append(bench._row(args.task, "train", n, **common, **r))
    bench.save_json(args.json, device, overrides, rows, complete=False)
  print_tables(rows)
  path = args.plot or (args.json.with_suffix(".png") if args.json is not None else None)
  if path is not None:
    plot(rows, path, device)
    print(f"wrote {path}")
  if args.json is not None:
    bench.save_json(args.json, device, overrides, rows, complete=True)
    print(f"wrote {args.json}")
  return 0

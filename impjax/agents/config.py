"""Hybrid SAC hyperparameters: one typed dataclass, its presets, defaults in one place.

Epoch sizes count low-level control steps (env steps), as MAPLE does: per epoch the whole env
batch advances `rollout_steps_per_env` control steps (or `env_steps_per_epoch / num_envs`),
and `updates_per_epoch` SGD steps run, interleaved in `num_chunks` chunks.
"""

from __future__ import annotations

import dataclasses
import math

from impjax import validation as v


@dataclasses.dataclass(frozen=True)
class SACConfig:
  """Hybrid SAC settings. The field defaults are the `fast` preset; `paper()` overrides them."""

  # Networks.
  policy_hidden_layer_sizes: tuple[int, ...] = (256, 256)
  q_hidden_layer_sizes: tuple[int, ...] = (256, 256)
  q_layer_norm: bool = False  # LayerNorm after each hidden layer of the critics
  # Optimisers (Adam everywhere; MAPLE's alpha lr is the policy lr).
  policy_learning_rate: float = 3e-4
  q_learning_rate: float = 3e-4
  alpha_learning_rate: float = 3e-4
  max_grad_norm: float | None = None  # None: no clipping (MAPLE)
  init_log_alpha: float = 0.0
  # Upper bound on both temperatures (None: unbounded, MAPLE). Once the task pays, the Q gaps
  # between primitives grow and the discrete entropy target drives alpha_s up with them until
  # the entropy bonus rivals the task reward; a cap keeps the bonus below it.
  max_alpha: float | None = None
  # SAC.
  batch_size: int = 512  # global, split over devices
  tau: float = 5e-3
  discount: float = 0.99
  reward_scale: float = 1.0  # the trainer's; the env applies the task reward scale (5)
  terminals_all_false: bool = True  # MAPLE: bootstrap through episode ends
  # Replay (global capacity, split over devices).
  replay_capacity: int = 1_000_000
  # Epoch structure.
  env_steps_per_epoch: int = 3000  # low-level steps for the whole batch, if not per env:
  rollout_steps_per_env: int | None = 16  # control steps per env per epoch (overrides)
  updates_per_epoch: int = 64
  num_chunks: int = 4  # rollout/update alternations per epoch
  prefill_env_steps: int = 30_000  # low-level steps with the initial policy before training
  # Entropy targets (MAPLE: 0.5 log K and -P; 0.97 log K and 0 during the schedule).
  target_entropy_factor_s: float = 0.5
  init_target_entropy_factor_s: float = 0.97
  target_entropy_p: float | None = None  # None: -max_param_dim
  init_target_entropy_p: float = 0.0
  # Env steps (low-level control steps over all envs, prefill included) from the start of
  # training during which the initial (near-uniform) targets hold: a length in env steps means
  # the same at every num_envs. MAPLE: 30k prefill + 200 epochs x 3000 = 630k. The `fast`
  # default is measured (docs/design.md, "Entropy phase"): long enough that a near-uniform
  # policy has put grasp/push/door rewards in the replay on every task.
  entropy_schedule_env_steps: int = 60_000
  # Env steps (from the start of training, prefill included) during which only the critics
  # learn: the policy and temperatures keep their initial values. Meant for a warm start
  # (`impjax train --init-from`), whose fresh replay holds only the new run's transitions (a
  # Wipe policy at 68 % fell to 20 % in 8.5k env steps of full updates, 42 % at 16.5k); held
  # for the first 8,192 env steps it still ended at 23 % at 16.5k (session 30): not a fix; a
  # prefill of 24,576 env steps (`prefill_env_steps`) kept 58 %.
  policy_delay_env_steps: int = 0
  # Deterministic eval (and checkpoint) cadence in env steps (rounded to whole epochs).
  eval_every_env_steps: int = 10_240

  def __post_init__(self):
    if self.max_alpha is not None and not (v.is_number(self.max_alpha) and self.max_alpha > 0):
      raise ValueError(f"max_alpha must be positive (or None for no cap), got {self.max_alpha!r}")
    v.check_fields(self, CHECKS)

  def rollout_steps(self, num_envs: int) -> int:
    """Control steps every env takes per epoch (a multiple of `num_chunks`)."""
    if self.rollout_steps_per_env is not None:
      steps = self.rollout_steps_per_env
    else:
      steps = math.ceil(self.env_steps_per_epoch / num_envs)
    return self.num_chunks * max(1, math.ceil(steps / self.num_chunks))

  def prefill_steps(self, num_envs: int) -> int:
    """Control steps every env takes before training."""
    return math.ceil(self.prefill_env_steps / num_envs)

  def epochs_for(self, env_steps: int, num_envs: int) -> int:
    """Whole epochs (at least one) closest to `env_steps` at `num_envs`."""
    per_epoch = self.rollout_steps(num_envs) * num_envs
    return max(1, round(env_steps / per_epoch))

  def updates_per_chunk(self) -> int:
    return math.ceil(self.updates_per_epoch / self.num_chunks)

  def replace(self, **overrides) -> SACConfig:
    return dataclasses.replace(self, **overrides)


# What each field allows (tests assert every field has an entry: add one with a new field).
CHECKS: dict[str, v.Kind] = {
  "policy_hidden_layer_sizes": v.sequence_of(v.POSITIVE_INT),
  "q_hidden_layer_sizes": v.sequence_of(v.POSITIVE_INT),
  "policy_learning_rate": v.POSITIVE,
  "q_learning_rate": v.POSITIVE,
  "alpha_learning_rate": v.POSITIVE,
  "max_grad_norm": v.optional(v.POSITIVE),
  "init_log_alpha": v.FINITE,
  "max_alpha": v.optional(v.POSITIVE),
  "batch_size": v.POSITIVE_INT,
  "tau": v.UNIT_OPEN_CLOSED,
  "discount": v.UNIT_OPEN_CLOSED,
  "reward_scale": v.POSITIVE,
  "terminals_all_false": v.BOOL,
  "replay_capacity": v.POSITIVE_INT,
  "env_steps_per_epoch": v.POSITIVE_INT,
  "rollout_steps_per_env": v.optional(v.POSITIVE_INT),
  "updates_per_epoch": v.POSITIVE_INT,
  "num_chunks": v.POSITIVE_INT,
  "prefill_env_steps": v.NON_NEGATIVE_INT,
  "target_entropy_factor_s": v.FINITE,
  "init_target_entropy_factor_s": v.FINITE,
  "target_entropy_p": v.optional(v.FINITE),
  "init_target_entropy_p": v.FINITE,
  "entropy_schedule_env_steps": v.NON_NEGATIVE_INT,
  "policy_delay_env_steps": v.NON_NEGATIVE_INT,
  "eval_every_env_steps": v.POSITIVE_INT,
  "q_layer_norm": v.BOOL,
}


def paper() -> SACConfig:
  """MAPLE / IMP-HRL paper settings (512x512, Adam 3e-5, 3000 env steps + 1000 updates).

  The task reward scale (5) and affordance lambda (10) of the paper's table are env settings.
  """
  return SACConfig(
    policy_hidden_layer_sizes=(512, 512),
    q_hidden_layer_sizes=(512, 512),
    policy_learning_rate=3e-5,
    q_learning_rate=3e-5,
    alpha_learning_rate=3e-5,
    batch_size=1024,
    tau=1e-3,
    discount=0.99,
    replay_capacity=1_000_000,
    env_steps_per_epoch=3000,
    rollout_steps_per_env=None,
    updates_per_epoch=1000,
    num_chunks=1,
    prefill_env_steps=30_000,
    entropy_schedule_env_steps=630_000,  # MAPLE: 30k prefill + 200 epochs of 3000
    eval_every_env_steps=3000,  # MAPLE evaluates every epoch
  )


def fast() -> SACConfig:
  """Many parallel envs, short epochs, larger learning rates and faster targets.

  With N envs an epoch is 16 control steps per env (16 N env steps, about 16 N / mean call
  length transitions) and 64 updates of 512 rows in 4 rollout/update chunks. This reuses each
  transition far less than MAPLE's 1000 x 1024 updates per 3000 env steps; raise
  `updates_per_epoch` for sample efficiency, lower it for wall-clock throughput.
  """
  return SACConfig()


def cpu() -> SACConfig:
  """A few dozen envs on a small CPU (the README's main command, the CPU learning suite).

  One SGD step of 256 rows per four env steps (128 per epoch of 16 steps x 32 envs), a short
  prefill, and LayerNorm critics with no temperature cap. Measured against the earlier preset
  (plain critics, `max_alpha=2`) on the same seeds (docs/results.md, "Item 2"): Door s0 kept
  94-100 % over the 65k env steps after its first success where the capped run fell to 53 %,
  and Lift s0 first passed 90 % at 75k env steps instead of 239k. Without the cap the discrete
  temperature rises during the entropy phase (to 14-19: the near-uniform target needs alpha of
  the size of the Q gaps) and falls back by itself after it (1.5-1.8); plain critics without
  the cap had collapsed after success (session 3: a Lift run from 91 % to 6 %).
  Adam stays at 3e-4: 1e-4 (MAPLE steps at 3e-5) delayed Lift's first 90 % (s1 126,976 env
  steps against 65,536) and did not steady the curve after it (docs/data/cpu-2026-12-20/lr/).
  """
  return fast().replace(
    updates_per_epoch=128,
    batch_size=256,
    prefill_env_steps=4096,
    q_layer_norm=True,
  )


def massive() -> SACConfig:
  """Thousands of envs on one accelerator (1k-16k; `num_envs` stays a CLI choice).

  The recipe the off-policy-at-scale anchors share (`reference/offpolicy_at_scale.md`): large
  batches with several SGD steps per vector step, LayerNorm critics to stay stable at that
  replay ratio, a large on-device replay, the update compiled once.

  - batch 8192: FastSAC and PQL use 8192, ManiSkill3 SAC 4096, FastTD3 32,768. On an H100 the
    256-wide update runs 699 SGD steps/s at 8192 against 223/s at 32,768 (3,689/s at 512), so
    8192 keeps most of the samples/s of the largest batch at 3x the steps/s.
  - 128 SGD steps per epoch (16 control steps per env) in 8 chunks: 8 SGD steps per vector
    control step (FastSAC: 8 per env step, ManiSkill3: 10, FastTD3: 2-8). A transition here is
    one primitive call of mean length L control steps, so an epoch stores about 16 N / L
    transitions and samples 128 x 8192 rows: each transition is drawn about 65,536 L / N times
    (L is a few control steps; with L = 4: 128x at 2,048 envs, 32x at 8,192). ManiSkill3 draws
    each about 40x, FastSAC 8 x 8192 / envs = 16-64x. At 8192 rows 128 steps cost ~0.18 s on
    an H100, below the rollout of 16 control steps x 2048 envs (at least 0.26 s: 20 substeps a
    control step at the 2.5M physics steps/s measured at 16,384 envs).
  - LayerNorm critics (`q_layer_norm`), as FastSAC and ManiSkill3 SAC.
  - replay 4M rows (float32 rows of 2 observations + action + 2: about 1 GB at Lift's 63
    entries): with L ~ 4, about 120 epochs of data at 8192 envs (ManiSkill3 keeps 100k rows at
    1024 envs; MAPLE 1M).
  - prefill 131,072 env steps (16 control steps at 8192 envs; about 4 batches of transitions at
    L = 4), so the first updates do not resample a handful of transitions.
  - the entropy schedule 500k env steps and eval every 65,536 env steps: the `fast` phase
    (60k env steps) would end inside the prefill at thousands of envs; 500k is a few epochs past
    it at 8192 envs and about the paper's 630k.
  Kept from `fast`: 256-wide networks, Adam 3e-4, tau 5e-3, discount 0.99 (the anchors' lower
  discount and C51 critics change the objective; not adopted unmeasured), no temperature cap.
  bf16 is not used: the SGD step is float32 throughout.
  """
  return fast().replace(
    q_layer_norm=True,
    batch_size=8192,
    updates_per_epoch=128,
    num_chunks=8,
    rollout_steps_per_env=16,
    replay_capacity=4_000_000,
    prefill_env_steps=131_072,
    entropy_schedule_env_steps=500_000,
    eval_every_env_steps=65_536,
  )


PRESETS = {"paper": paper, "fast": fast, "cpu": cpu, "massive": massive}
DEFAULT_PRESET = "fast"


def auto_preset() -> str:
  """'cpu' when JAX runs on the CPU, else 'fast' (thousands of envs on an accelerator)."""
  import jax

  return "cpu" if jax.default_backend() == "cpu" else "fast"


def get_config(name: str = DEFAULT_PRESET, **overrides) -> SACConfig:
  """A preset by name ('auto': `auto_preset()`), with field overrides; unknown names raise
  ValueError."""
  if name == "auto":
    name = auto_preset()
  if name not in PRESETS:
    raise ValueError(f"unknown SAC preset {name!r}; valid: {sorted(PRESETS)}")
  valid = [f.name for f in dataclasses.fields(SACConfig)]
  for key in overrides:
    if key not in valid:
      raise ValueError(f"unknown SAC option {key!r}; valid options: {', '.join(valid)}")
  return PRESETS[name]().replace(**overrides)

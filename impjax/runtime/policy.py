"""The hybrid policy's deterministic forward pass in numpy (``HybridPolicyModule`` +
``make_inference_fn(deterministic=True)``): argmax primitive, tanh of that head's mean."""

from __future__ import annotations

import numpy as np

LOGIT_LIMIT = 10.0  # agents/networks.py


def _batched_mlp(weights: dict[str, np.ndarray], head: str, obs: np.ndarray) -> np.ndarray:
  """``BatchedMLP`` with a shared input: obs ``[d]`` -> ``[num_heads, out]`` (ReLU hidden)."""
  n = sum(1 for k in weights if k.startswith(f"{head}/kernel_"))
  x = np.broadcast_to(obs, (weights[f"{head}/kernel_0"].shape[0], obs.shape[-1]))
  for i in range(n):
    x = np.einsum("hi,hij->hj", x, weights[f"{head}/kernel_{i}"]) + weights[f"{head}/bias_{i}"]
    if i < n - 1:
      x = np.maximum(x, 0.0)
  return x


class NumpyPolicy:
  """``act(obs) -> (local primitive index, params [P] in [-1, 1], logits [K])``."""

  def __init__(self, weights: dict[str, np.ndarray], num_primitives: int, param_size: int):
    # float64: the float32 weights' products are exact enough that the JAX float32 pass is
    # matched to ~1e-6 (tests/test_runtime.py).
    self.weights = {k: np.asarray(v, np.float64) for k, v in weights.items()}
    self.num_primitives = num_primitives
    self.param_size = param_size
    out_task = self.weights[f"task/bias_{self._depth('task') - 1}"].shape[-1]
    out_param = self.weights[f"param/bias_{self._depth('param') - 1}"].shape
    if out_task != num_primitives or out_param != (num_primitives, 2 * param_size):
      raise ValueError(
        f"weights give {out_task} logits and heads {out_param}; the metadata says "
        f"{num_primitives} primitives with {param_size} parameters"
      )
    self.observation_size = self.weights["task/kernel_0"].shape[1]

  def _depth(self, head: str) -> int:
    return sum(1 for k in self.weights if k.startswith(f"{head}/kernel_"))

  def heads(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(logits [K] clipped to +-10, means [K, P])."""
    obs = np.asarray(obs, np.float64)
    if obs.shape != (self.observation_size,):
      raise ValueError(f"observation has shape {obs.shape}; expected ({self.observation_size},)")
    logits = np.clip(_batched_mlp(self.weights, "task", obs)[0], -LOGIT_LIMIT, LOGIT_LIMIT)
    mean = _batched_mlp(self.weights, "param", obs)[:, : self.param_size]
    return logits, mean

  def act(self, obs: np.ndarray) -> tuple[int, np.ndarray, np.ndarray]:
    logits, mean = self.heads(obs)
    k = int(np.argmax(logits))  # first maximum, as jnp.argmax
    return k, np.tanh(mean[k]), logits

  def action(self, obs: np.ndarray) -> np.ndarray:
    """The MAPLE-layout action ``[one_hot(k), tanh(mean_k)]`` (what the JAX policy returns)."""
    k, theta, _ = self.act(obs)
    one_hot = np.zeros(self.num_primitives)
    one_hot[k] = 1.0
    return np.concatenate([one_hot, theta])

"""Small-matrix linear algebra on CPU without jaxlib's LAPACK calls (a deadlock workaround).

jaxlib 0.10.x runs each batched LAPACK call (``potrf``, ``trsm``, ``getrf``, ...) by splitting
the batch over XLA:CPU's intra-op thread pool and blocking until the chunks finish
(``jax::ParallelBatchMap``). When the thunk executor runs as many independent LAPACK calls at
once as the pool has threads, every pool thread waits for work queued behind itself: the
process hangs for ever at 0 % CPU (gdb: all ``tf_XLAEigen`` workers in
``BlockingCounter::Wait`` under ``CholeskyFactorization``). The pool has one thread per core,
so on a 2-core machine two concurrent calls suffice; a vmapped ``mjx.step`` has two Cholesky
factorisations and four triangular solves, the impedance controller three LU inverses, and
``impjax bench`` hung on 256 vmapped ``mjx.step`` calls within seconds. jaxlib 0.11.1+
compiles that parallel path out of open-source builds; ``--xla_cpu_multi_thread_eigen=false``
does not help here.

:func:`install` replaces the CPU lowerings of ``cholesky``, ``triangular_solve`` and ``lu`` for
matrices up to :data:`MAX_N` (MJX's 15x15 mass matrix, the controller's 3x3..7x7) with plain
XLA code: unrolled column-Cholesky and substitution loops, and JAX's own blocked LU
(``jax._src.lax.linalg._lu_python``, its fallback for platforms without LAPACK). It vectorises
across the batch and runs as fast as the LAPACK loop or faster (docs/benchmarks.md). Larger
matrices and other platforms keep their lowerings. ``IMPJAX_KEEP_LAPACK=1`` skips it.
``IMPJAX_SMALL_LINALG=cpu,cuda`` also installs it for CUDA (an experiment: MJX's own Cholesky
factorisations as fused XLA code instead of cuSOLVER calls; docs/benchmarks.md has the figures).
It relies on jax internals (``jax._src``), checked on jax 0.10.2; if they moved it warns and
does nothing.
"""

from __future__ import annotations

import os
import warnings

MAX_N = 32  # unrolled code grows as n (Cholesky) and n (substitution) steps: fine up to ~32
_installed = False


def _cholesky_small(x):
  """Lower Cholesky factor by columns (NaN where ``x`` is not positive definite, as LAPACK's)."""
  import jax.numpy as jnp

  n = x.shape[-1]
  chol = jnp.zeros_like(x)
  for j in range(n):
    s = x[..., j:, j] - jnp.einsum("...ik,...k->...i", chol[..., j:, :j], chol[..., j, :j])
    chol = chol.at[..., j:, j].set(s / jnp.sqrt(s[..., :1]))
  return chol


def _triangular_solve_small(
  a, b, *, left_side: bool, lower: bool, transpose_a: bool, conjugate_a: bool,
  unit_diagonal: bool,
):  # fmt: skip
  """``op(a) x = b`` (left side) or ``x op(a) = b`` by substitution, one row per step."""
  import jax.numpy as jnp

  if conjugate_a:
    a = jnp.conj(a)
  if transpose_a:
    a, lower = jnp.swapaxes(a, -1, -2), not lower
  if not left_side:  # x a = b  <=>  a^T x^T = b^T
    a, lower, b = jnp.swapaxes(a, -1, -2), not lower, jnp.swapaxes(b, -1, -2)
  n = a.shape[-1]
  x = jnp.zeros_like(b)
  for i in range(n) if lower else range(n - 1, -1, -1):
    done = slice(0, i) if lower else slice(i + 1, n)
    r = b[..., i, :] - jnp.einsum("...k,...kj->...j", a[..., i, done], x[..., done, :])
    if not unit_diagonal:
      r = r / a[..., i, i][..., None]
    x = x.at[..., i, :].set(r)
  return x if left_side else jnp.swapaxes(x, -1, -2)


def install() -> bool:
  """Registers the small-matrix CPU lowerings (idempotent). Returns whether they are active."""
  global _installed
  if _installed:
    return True
  if os.environ.get("IMPJAX_KEEP_LAPACK") == "1":
    return False
  try:
    from jax._src.interpreters import mlir
    from jax._src.lax import linalg

    platforms = [p for p in os.environ.get("IMPJAX_SMALL_LINALG", "cpu").split(",") if p]
    prims = (linalg.cholesky_p, linalg.triangular_solve_p, linalg.lu_p)
    originals = {
      (prim, platform): mlir._platform_specific_lowerings[platform][prim].rule
      for platform in platforms
      for prim in prims
    }
    lu_generic = linalg._lu_python
  except (ImportError, AttributeError, KeyError) as e:  # jax internals moved
    warnings.warn(f"impjax: small-matrix CPU linalg not installed ({e!r})", stacklevel=2)
    return False

  small = {
    linalg.cholesky_p: mlir.lower_fun(_cholesky_small, multiple_results=False),
    linalg.triangular_solve_p: mlir.lower_fun(_triangular_solve_small, multiple_results=False),
    linalg.lu_p: mlir.lower_fun(lu_generic, multiple_results=True),
  }

  def make_rule(prim, platform):
    original, replacement = originals[prim, platform], small[prim]

    def rule(ctx, *args, **params):
      if max(ctx.avals_in[0].shape[-2:]) <= MAX_N:
        # The LU fallback takes no parameters; the others keep theirs.
        return replacement(ctx, *args, **({} if prim is linalg.lu_p else params))
      return original(ctx, *args, **params)

    return rule

  for prim, platform in originals:
    mlir.register_lowering(prim, make_rule(prim, platform), platform=platform)
  _installed = True
  return True


__all__ = ["MAX_N", "install"]

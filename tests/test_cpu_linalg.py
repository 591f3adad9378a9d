"""impjax._cpu_linalg: the small-matrix CPU lowerings agree with numpy and avoid LAPACK calls."""

from __future__ import annotations

import re

import jax
import jax.numpy as jnp
import jax.scipy.linalg as jsl
import numpy as np
import pytest

from impjax import _cpu_linalg

pytestmark = pytest.mark.skipif(jax.default_backend() != "cpu", reason="CPU lowering only")


@pytest.fixture(scope="module", autouse=True)
def _installed():
  assert _cpu_linalg.install()


def _spd(rng, batch, n):
  a = rng.normal(size=(batch, n, n))
  return (a @ np.swapaxes(a, -1, -2) + n * np.eye(n)).astype(np.float32)


def _custom_calls(fn, *args) -> list[str]:
  return re.findall(r"custom_call @(\w+)", jax.jit(fn).lower(*args).as_text())


@pytest.mark.parametrize("n", [3, 7, 15])
def test_cholesky_inverse_and_solves_match_numpy(n):
  rng = np.random.default_rng(n)
  spd = _spd(rng, 6, n)
  b = rng.normal(size=(6, n, 2)).astype(np.float32)
  chol = np.linalg.cholesky(spd.astype(np.float64))
  tol = dict(rtol=2e-4, atol=2e-4)
  np.testing.assert_allclose(jax.jit(jnp.linalg.cholesky)(spd), chol, **tol)
  inv = np.linalg.inv(spd.astype(np.float64))
  np.testing.assert_allclose(jax.jit(jnp.linalg.inv)(spd), inv, rtol=1e-3, atol=1e-5)
  np.testing.assert_allclose(
    jax.jit(jnp.linalg.solve)(spd, b), np.linalg.solve(spd.astype(np.float64), b), **tol
  )
  got = jax.jit(lambda c, b: jsl.cho_solve((c, True), b))(chol.astype(np.float32), b)
  np.testing.assert_allclose(got, np.linalg.solve(spd.astype(np.float64), b), **tol)


@pytest.mark.parametrize("left_side", [True, False])
@pytest.mark.parametrize("lower", [True, False])
@pytest.mark.parametrize("transpose_a", [True, False])
@pytest.mark.parametrize("unit_diagonal", [True, False])
def test_triangular_solve_every_variant(left_side, lower, transpose_a, unit_diagonal):
  rng = np.random.default_rng(0)
  n, k = 5, 3
  a = rng.normal(size=(2, n, n)) + 4 * np.eye(n)
  a = np.tril(a) if lower else np.triu(a)
  a_eff = a.copy()
  if unit_diagonal:
    a_eff[:, np.arange(n), np.arange(n)] = 1.0
  op = np.swapaxes(a_eff, -1, -2) if transpose_a else a_eff
  b = rng.normal(size=(2, n, k) if left_side else (2, k, n))
  expected = (
    np.linalg.solve(op, b)
    if left_side
    else np.swapaxes(np.linalg.solve(np.swapaxes(op, -1, -2), np.swapaxes(b, -1, -2)), -1, -2)
  )
  f = jax.jit(
    lambda a, b: jax.lax.linalg.triangular_solve(
      a, b, left_side=left_side, lower=lower, transpose_a=transpose_a,
      unit_diagonal=unit_diagonal,
    )
  )  # fmt: skip
  np.testing.assert_allclose(f(a.astype(np.float32), b.astype(np.float32)), expected, atol=1e-4)


def test_small_matrices_avoid_lapack_large_keep_it():
  small = jnp.zeros((8, 15, 15))
  calls = _custom_calls(lambda x: jnp.linalg.inv(x) + jnp.linalg.cholesky(x), small)
  assert not [c for c in calls if c.startswith("lapack_")]
  n = _cpu_linalg.MAX_N + 1
  calls = _custom_calls(jnp.linalg.cholesky, jnp.zeros((2, n, n)))
  assert any(c.startswith("lapack_") and "potrf" in c for c in calls)


def test_not_positive_definite_gives_nan_like_lapack():
  bad = jnp.array([[1.0, 2.0], [2.0, 1.0]])
  assert np.isnan(np.asarray(jax.jit(jnp.linalg.cholesky)(bad))).any()

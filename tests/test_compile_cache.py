"""The persistent compilation cache: where it goes, who wins, and that a repeat is a disk read.

Each case runs a fresh interpreter: JAX reads the cache settings when it starts, and this pytest
process's JAX started long ago.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

# Imports impjax (which configures the cache), jits one small program, reports where the cache
# is and what the compile counters saw.
PROBE = """
import json, sys
{pre}
import impjax
import jax, jax.numpy as jnp
from impjax import _compile_cache as cc
cc.listen()
f = jax.jit(lambda x: jnp.sin(x) @ jnp.cos(x).T + 3.0)
f(jnp.ones((64, 64))).block_until_ready()
s = cc.compile_stats()
print(json.dumps({{"dir": jax.config.jax_compilation_cache_dir, "hits": s.cache_hits,
                  "writes": s.cache_writes, "programs": s.programs, "summary": s.summary()}}))
"""

CLEAR = ("IMPJAX_CACHE_DIR", "JAX_COMPILATION_CACHE_DIR", "XDG_CACHE_HOME")


# The same with a host callback in the program, as the "c" backend's physics has.
CALLBACK_PROBE = PROBE.replace(
  "f = jax.jit(lambda x: jnp.sin(x)", "f = jax.jit(lambda x: jax.pure_callback(np.sin, x, x)"
).replace("import jax, jax.numpy as jnp", "import jax, jax.numpy as jnp, numpy as np")


def _probe(env_updates: dict[str, str], pre: str = "", probe: str = PROBE) -> dict:
  env = {k: v for k, v in os.environ.items() if k not in CLEAR}
  env.update(env_updates)
  out = subprocess.run(
    [sys.executable, "-c", probe.format(pre=pre)],
    env=env,
    capture_output=True,
    text=True,
    timeout=300,
  )
  assert out.returncode == 0, out.stderr
  return json.loads(out.stdout.strip().splitlines()[-1])


def test_default_is_under_xdg_cache_home(tmp_path):
  r = _probe({"XDG_CACHE_HOME": str(tmp_path)})
  assert r["dir"] == str(tmp_path / "impjax" / "jax")


def test_second_identical_compile_is_served_from_the_cache(tmp_path):
  env = {"IMPJAX_CACHE_DIR": str(tmp_path / "c")}
  first = _probe(env)
  assert first["dir"] == str(tmp_path / "c")
  assert first["hits"] == 0 and first["writes"] >= 1, first
  assert os.listdir(tmp_path / "c"), "nothing written to the cache folder"
  second = _probe(env)
  assert second["hits"] >= 1 and second["writes"] == 0, second
  assert f"cache: {second['hits']} hit" in second["summary"]


def test_off_turns_it_off(tmp_path):
  r = _probe({"IMPJAX_CACHE_DIR": "off", "XDG_CACHE_HOME": str(tmp_path)})
  assert r["dir"] is None
  assert r["hits"] == 0 and r["writes"] == 0
  assert "cache off" in r["summary"]
  assert not (tmp_path / "impjax").exists()


def test_users_jax_setting_wins(tmp_path):
  mine = str(tmp_path / "mine")
  r = _probe({"JAX_COMPILATION_CACHE_DIR": mine, "IMPJAX_CACHE_DIR": str(tmp_path / "ours")})
  assert r["dir"] == mine
  # Set through jax.config before impjax is imported: kept as well.
  pre = f"import jax; jax.config.update('jax_compilation_cache_dir', {mine!r})"
  r = _probe({"IMPJAX_CACHE_DIR": str(tmp_path / "ours")}, pre=pre)
  assert r["dir"] == mine


def test_jax_imported_first_still_gets_the_cache(tmp_path):
  r = _probe({"IMPJAX_CACHE_DIR": str(tmp_path / "c")}, pre="import jax")
  assert r["dir"] == str(tmp_path / "c")
  assert r["writes"] >= 1


def test_host_callback_programs_are_not_cached_as_the_c_backend_note_says(tmp_path):
  # train_run prints uncached_compile_note for backend=c runs; drop the note when JAX starts
  # caching programs with host callbacks and this fails.
  from envs_mjx.base import TaskConfig
  from impjax.train_run import uncached_compile_note

  assert "pure_callback(np.sin" in CALLBACK_PROBE and "numpy as np" in CALLBACK_PROBE
  env = {"IMPJAX_CACHE_DIR": str(tmp_path / "c")}
  first = _probe(env, probe=CALLBACK_PROBE)
  second = _probe(env, probe=CALLBACK_PROBE)
  # The helper programs around it (ones, cos) are written and then read back; the program
  # with the callback is compiled again, as in the first run.
  assert first["writes"] == first["programs"] - 1, first
  assert second["hits"] == first["writes"] and second["programs"] == first["programs"], second
  assert second["writes"] == 0, second
  assert uncached_compile_note(TaskConfig()) is None
  assert "backend=c" in uncached_compile_note(TaskConfig(backend="c"))

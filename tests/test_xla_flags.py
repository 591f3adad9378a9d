"""``import impjax`` sets the XLA:CPU fusion flag before JAX starts, keeping the user's flags.

Each case runs in a fresh interpreter: the flag only matters before JAX initialises a backend,
and this pytest process has long since imported JAX.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

from impjax._xla_flags import CPU_FUSION_FLAG

# Records XLA_FLAGS at the moment anything first imports jax (a meta-path hook), then imports
# the module, then jax itself, and reports both values.
PROBE = """
import json, os, sys
seen = {{}}
class Hook:
  def find_spec(self, name, path=None, target=None):
    if name == "jax" and "at_jax_import" not in seen:
      seen["at_jax_import"] = os.environ.get("XLA_FLAGS")
    return None
sys.meta_path.insert(0, Hook())
import {module}
import jax
print(json.dumps({{"flags": os.environ.get("XLA_FLAGS"), "at_jax_import": seen["at_jax_import"]}}))
"""


def _probe(env_updates: dict[str, str], module: str = "impjax") -> dict:
  env = {k: v for k, v in os.environ.items() if k not in ("XLA_FLAGS", "IMPJAX_KEEP_XLA_FLAGS")}
  env.update(env_updates)
  out = subprocess.run(
    [sys.executable, "-c", PROBE.format(module=module)],
    env=env,
    capture_output=True,
    text=True,
    check=True,
    timeout=120,
  )
  return json.loads(out.stdout.strip().splitlines()[-1])


def test_clean_env_gets_the_flag():
  res = _probe({})
  assert res["flags"] == CPU_FUSION_FLAG
  assert "xla_cpu_disable_new_fusion_emitters=true" in res["flags"]
  # The flag is in place before JAX is first imported (it is read when the backend starts).
  assert res["at_jax_import"] == CPU_FUSION_FLAG


def test_existing_flags_are_kept_and_appended_to():
  user = "--xla_dump_to=/tmp/impjax_dump --xla_dump_hlo_as_text"
  res = _probe({"XLA_FLAGS": user})
  assert res["flags"] == f"{user} {CPU_FUSION_FLAG}"


def test_user_choice_of_the_emitter_flag_is_respected():
  user = "--xla_cpu_use_fusion_emitters=true"  # a user deliberately re-enabling the emitters
  assert _probe({"XLA_FLAGS": user})["flags"] == user
  already = f"--xla_force_host_platform_device_count=2 {CPU_FUSION_FLAG}"
  assert _probe({"XLA_FLAGS": already})["flags"] == already  # not appended twice


def test_keep_flags_opt_out():
  assert _probe({"IMPJAX_KEEP_XLA_FLAGS": "1"})["flags"] is None
  user = "--xla_dump_to=/tmp/impjax_dump"
  assert _probe({"IMPJAX_KEEP_XLA_FLAGS": "1", "XLA_FLAGS": user})["flags"] == user


def test_envs_package_sets_it_too():
  # Scripts that import only the env package (and JAX after it) get the flag as well.
  res = _probe({}, module="envs_mjx")
  assert res["flags"] == res["at_jax_import"] == CPU_FUSION_FLAG

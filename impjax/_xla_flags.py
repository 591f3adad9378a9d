"""Sets the XLA:CPU flag that keeps MJX usable on CPU, before JAX starts.

XLA:CPU's new loop-fusion emitters (jaxlib >= 0.7.1) make MJX kinematics exponentially slow in
kinematic-tree depth (a Panda step: ~0.6 s instead of ~1.6 ms; google-deepmind/mujoco#2957,
jax-ml/jax#33761). The extra-option form is used because an unknown extra option is ignored,
whereas an unknown plain flag aborts the process. The GPU compiler does not read it.
"""

from __future__ import annotations

import os

CPU_FUSION_FLAG = "--xla_backend_extra_options=xla_cpu_disable_new_fusion_emitters=true"


def configure_xla_flags() -> str:
  """Appends the CPU fusion flag to ``XLA_FLAGS`` (keeping the user's flags); returns the value.

  Set ``IMPJAX_KEEP_XLA_FLAGS=1`` to leave ``XLA_FLAGS`` untouched.
  """
  flags = os.environ.get("XLA_FLAGS", "")
  if os.environ.get("IMPJAX_KEEP_XLA_FLAGS") == "1":
    return flags
  if "xla_cpu_disable_new_fusion_emitters" not in flags and (
    "xla_cpu_use_fusion_emitters" not in flags
  ):
    flags = (flags + " " + CPU_FUSION_FLAG).strip()
    os.environ["XLA_FLAGS"] = flags
  return flags


configure_xla_flags()

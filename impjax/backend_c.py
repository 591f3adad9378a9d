"""Moved to :mod:`envs_mjx.backend_c` (the env layer owns its physics); kept as a re-export so
existing callers (`impjax/bench.py`) keep working."""

from envs_mjx.backend_c import STATE_SPEC, CPhysics, allow_frame_writes  # noqa: F401

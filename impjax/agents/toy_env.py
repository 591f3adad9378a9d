"""Moved to :mod:`envs_mjx.toy` (`envs_mjx.make("toy")`); kept as a re-export for old imports."""

from envs_mjx.toy import ToyPrimitiveEnv  # noqa: F401

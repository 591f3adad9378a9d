"""impjax: IMP-HRL (impedance-primitive hierarchical RL) on JAX/MJX."""

from impjax import _xla_flags  # noqa: F401  (must run before JAX initialises a backend)

__version__ = "0.1.0"

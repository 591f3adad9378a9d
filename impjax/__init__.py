"""impjax: IMP-HRL (impedance-primitive hierarchical RL) on JAX/MJX."""

import time as _time

# Both must run before JAX initialises a backend (JAX reads these variables at import).
from impjax import _xla_flags  # noqa: F401  isort: skip
from impjax import _compile_cache  # isort: skip

START_TIME = _time.time()  # for the start-up breakdown (impjax.startup)
_compile_cache.configure_compilation_cache()

__version__ = "0.1.0"

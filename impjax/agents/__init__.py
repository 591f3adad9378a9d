"""Hybrid SAC (MAPLE's algorithm) for parameterised primitives, Brax `training/` style.

Modules: `replay` (on-device circular buffer), `networks` (task/parameter policies, twin Q),
`losses` (hybrid SAC losses), `acting` (control-step rollouts, evaluation), `config`
(`SACConfig` presets), `train` (the jitted, data-parallel training loop), `types`
(`Transition`; the env `State` and protocol are re-exported from `envs_mjx.types`). The cheap
env with the primitive interface, for tests, is `envs_mjx.toy`.
"""

"""toolsense: choose and use a tool by active perception of an unknown ingredient.

Layers, lowest first: ``world`` (MuJoCo kitchen, no torch) -> ``data`` (episodes on disk)
-> ``model`` (CAE + MTRNN, no MuJoCo) -> ``perception`` / ``control`` (latent search and the
closed loop) -> ``experiments`` -> ``cli``. A lower layer never imports an upper one.
"""

import os as _os

# MuJoCo picks its OpenGL backend when it is first imported; a headless machine has no display,
# so default to EGL unless the user chose a backend (e.g. MUJOCO_GL=osmesa) themselves.
_os.environ.setdefault("MUJOCO_GL", "egl")
if _os.environ["MUJOCO_GL"] in ("egl", "osmesa"):
    _os.environ.setdefault("PYOPENGL_PLATFORM", _os.environ["MUJOCO_GL"])

__version__ = "0.1.0"

ENV_ID = "toolsense/Kitchen-v0"
EPISODE_STEPS = 434
"""The default world's episode length, stir_steps + motion_steps (142 + 292, ``world.WorldConfig``):
the registered spec's ``max_episode_steps``; ``gym.make(ENV_ID, max_episode_steps=n)`` for other worlds."""


def _register_environment() -> None:
    """Make ``gym.make(ENV_ID)`` work right after ``import toolsense``: registering names the entry
    point as a string, so neither MuJoCo nor torch is imported until an environment is made."""
    import gymnasium

    if ENV_ID not in gymnasium.registry:
        gymnasium.register(id=ENV_ID, entry_point="toolsense.world.env:KitchenEnv", max_episode_steps=EPISODE_STEPS)


_register_environment()

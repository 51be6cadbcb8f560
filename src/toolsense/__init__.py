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

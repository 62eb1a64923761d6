"""The OpenGL side: pyrender through OSMesa, one off-screen renderer per image size, and the
clear message when rendering cannot run here. Imported first by :mod:`dexavatar.render`, which
sets ``PYOPENGL_PLATFORM`` before anything can import OpenGL."""
from __future__ import annotations

import atexit
import os
import sys

_OPENGL_PREIMPORTED = "OpenGL" in sys.modules and "PYOPENGL_PLATFORM" not in os.environ
os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")

__all__ = ["RenderUnavailable", "free_renderers"]

_INSTALL_HINT = (
    "To enable off-screen rendering: install OSMesa as root (`apt-get install -y libosmesa6`), "
    "then `pip install pyrender2==0.2.2`; PYOPENGL_PLATFORM=osmesa must be set before pyrender "
    "(or OpenGL) is first imported (importing dexavatar.render first sets it)."
)

_RENDERERS: dict[tuple[int, int], object] = {}


class RenderUnavailable(RuntimeError):
    """Off-screen rendering cannot run here (pyrender, PyOpenGL or OSMesa missing or broken)."""


# ----------------------------------------------------------------------------------------------
# pyrender access
# ----------------------------------------------------------------------------------------------

def _unavailable(cause: BaseException) -> RenderUnavailable:
    """A RenderUnavailable naming ``cause`` and what to install."""
    extra = ""
    if _OPENGL_PREIMPORTED:
        extra = (" Note: OpenGL was imported before dexavatar.render without PYOPENGL_PLATFORM set, "
                 "so PyOpenGL may have picked another platform; set the variable first.")
    platform = os.environ.get("PYOPENGL_PLATFORM")
    return RenderUnavailable(f"Off-screen rendering is unavailable ({type(cause).__name__}: {cause}; "
                             f"PYOPENGL_PLATFORM={platform!r}). {_INSTALL_HINT}{extra}")


def _pyrender():
    """The pyrender module, imported on first use; RenderUnavailable if it cannot be."""
    try:
        import pyrender
    except Exception as error:  # ImportError, or OpenGL failing to find libOSMesa
        raise _unavailable(error) from error
    return pyrender


def _renderer(width: int, height: int):
    """The cached ``pyrender.OffscreenRenderer`` for ``width`` x ``height``, created on first use."""
    key = (int(width), int(height))
    if key not in _RENDERERS:
        pyrender = _pyrender()
        try:
            _RENDERERS[key] = pyrender.OffscreenRenderer(*key)
        except Exception as error:
            raise _unavailable(error) from error
    return _RENDERERS[key]


def _free(key: tuple[int, int]) -> None:
    renderer = _RENDERERS.pop(key, None)
    if renderer is not None:
        try:
            renderer.delete()
        except Exception:  # a context already torn down at exit
            pass


def free_renderers() -> None:
    """Delete every cached renderer and its OpenGL context (they are recreated on demand)."""
    for key in list(_RENDERERS):
        _free(key)


atexit.register(free_renderers)

"""The one place that creates the OpenGL context, and the small GL helpers every pass uses.

Everything GL in the project goes through :func:`create_context`. It asks for a headless EGL
context (Mesa's llvmpipe on a machine without a GPU, the vendor's EGL on an NVIDIA machine),
checks the version and the features the passes need, and fails with a message that names the
system packages to install.
"""

from __future__ import annotations

import logging
from typing import Any

import moderngl
import numpy as np

from renderer.maths import gl_matrix

log = logging.getLogger(__name__)

REQUIRED_GL_VERSION = 430  # compute shaders, SSBOs, image load/store
MESA_EGL_PACKAGES = "libegl1 libgl1 libegl-mesa0 libgl1-mesa-dri libgles2"


class GLContextError(RuntimeError):
    """No usable OpenGL context could be created."""


def create_context() -> moderngl.Context:
    """Create a standalone headless OpenGL context through EGL.

    Returns
    -------
    moderngl.Context
        A core-profile context of at least OpenGL 4.3.
    """
    try:
        # The versioned sonames: runtime-only systems (containers, driver installs) have no libGL.so.
        ctx = moderngl.create_context(standalone=True, backend="egl", require=REQUIRED_GL_VERSION,
                                      libgl="libGL.so.1", libegl="libEGL.so.1")
    except Exception as exc:  # moderngl raises bare Exceptions from the loader
        raise GLContextError(
            f"could not create a headless EGL OpenGL {REQUIRED_GL_VERSION // 100}."
            f"{REQUIRED_GL_VERSION % 100 // 10} context ({exc}). On Debian/Ubuntu install Mesa's EGL: "
            f"apt-get install -y {MESA_EGL_PACKAGES}; on an NVIDIA machine the driver's EGL "
            "(libnvidia-egl, glvnd's libEGL) must be present."
        ) from exc
    if ctx.version_code < REQUIRED_GL_VERSION:
        version = ctx.info.get("GL_VERSION")
        ctx.release()
        raise GLContextError(f"OpenGL {version} is too old: the renderer needs 4.3 (compute shaders)")
    log.info("GL context: %s, %s", ctx.info["GL_RENDERER"], ctx.info["GL_VERSION"])
    return ctx


def describe_context(ctx: moderngl.Context) -> dict[str, str]:
    """The renderer and version strings, for logs, benchmarks and reports."""
    return {"renderer": str(ctx.info["GL_RENDERER"]), "version": str(ctx.info["GL_VERSION"])}


def check_gl_error(ctx: moderngl.Context, where: str) -> None:
    """Raise if the GL error flag is set; `where` says which step left it."""
    error = ctx.error
    if error != "GL_NO_ERROR":
        raise RuntimeError(f"OpenGL error after {where}: {error}")


def set_uniforms(program: Any, **values: Any) -> None:
    """Set the uniforms a program has; names the compiler optimised away are skipped.

    A (4, 4) array is a row-major matrix (written column-major for GLSL), another array a vector;
    bytes are written as they are (a uniform array, packed to its full declared length).
    """
    for name, value in values.items():
        if name not in program:
            continue
        if isinstance(value, bytes):
            program[name].write(value)
        elif isinstance(value, np.ndarray) and value.shape == (4, 4):
            program[name].write(gl_matrix(value))
        elif isinstance(value, np.ndarray):
            program[name].value = tuple(float(v) for v in value)
        else:
            program[name].value = value


def bind_textures(program: Any, textures: dict[str, moderngl.Texture], first_unit: int = 0) -> None:
    """Bind sampler uniforms by name to consecutive texture units."""
    for unit, (name, texture) in enumerate(textures.items(), start=first_unit):
        if name in program:
            texture.use(unit)
            program[name].value = unit

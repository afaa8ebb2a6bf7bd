"""Two GL 4.3 calls moderngl does not expose, taken from EGL's proc address for the current context.

- :func:`fill_buffer`: ``glClearBufferData``, a buffer filled with one 32-bit word on the device.
  moderngl's ``Buffer.clear`` maps the buffer and writes it from the CPU: with a 4-byte pattern 40 ms for
  the 16 MB ISM words of 1024 VPLs on llvmpipe, against 0.6-0.9 ms for this (and on a GPU no map, so no
  wait for the device, and no bus traffic).
- :func:`copy_texture`: ``glCopyImageSubData``, one texture's level 0 into another of the same size and
  format (1.6 ms for a 2048x2048 r32f atlas on llvmpipe).
"""

from __future__ import annotations

import ctypes
from functools import cache
from typing import TYPE_CHECKING, Any

from renderer.core.gl import LIBEGL

if TYPE_CHECKING:
    import moderngl

GL_SHADER_STORAGE_BUFFER, GL_TEXTURE_2D = 0x90D2, 0x0DE1
GL_R32UI, GL_RED_INTEGER, GL_UNSIGNED_INT = 0x8236, 0x8D94, 0x1405

_uint, _int = ctypes.c_uint, ctypes.c_int
_SIGNATURES: dict[str, tuple[Any, ...]] = {
    "glBindBuffer": (_uint, _uint),
    "glClearBufferData": (_uint, _uint, _uint, _uint, ctypes.c_void_p),
    "glCopyImageSubData": (_uint, _uint, _int, _int, _int, _int) * 2 + (_int, _int, _int),
}


@cache
def _gl(name: str) -> Any:
    """The entry point `name` (EGL 1.5 and EGL_KHR_get_all_proc_addresses give core functions too)."""
    egl = ctypes.CDLL(LIBEGL)
    egl.eglGetProcAddress.restype = ctypes.c_void_p
    egl.eglGetProcAddress.argtypes = [ctypes.c_char_p]
    address = egl.eglGetProcAddress(name.encode())
    if not address:
        raise RuntimeError(f"EGL has no entry point {name}")
    return ctypes.CFUNCTYPE(None, *_SIGNATURES[name])(address)


def fill_buffer(buffer: moderngl.Buffer, word: int) -> None:
    """Every 32-bit word of `buffer` set to `word`, on the device."""
    value = ctypes.c_uint32(word)
    _gl("glBindBuffer")(GL_SHADER_STORAGE_BUFFER, buffer.glo)
    _gl("glClearBufferData")(GL_SHADER_STORAGE_BUFFER, GL_R32UI, GL_RED_INTEGER, GL_UNSIGNED_INT, ctypes.byref(value))


def copy_texture(source: moderngl.Texture, target: moderngl.Texture) -> None:
    """`source`'s level 0 into `target` (same size and format), on the device."""
    if source.size != target.size or source.dtype != target.dtype or source.components != target.components:
        raise ValueError(f"copy_texture: {source.size} {source.dtype} x{source.components} into "
                         f"{target.size} {target.dtype} x{target.components}")
    width, height = source.size
    _gl("glCopyImageSubData")(source.glo, GL_TEXTURE_2D, 0, 0, 0, 0, target.glo, GL_TEXTURE_2D, 0, 0, 0, 0,
                              width, height, 1)

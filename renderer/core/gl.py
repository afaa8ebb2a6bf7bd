"""The one place that creates the OpenGL context, and the small GL helpers every pass uses.

Everything GL in the project goes through :func:`create_context`. It lists the EGL devices, picks one
(the first that advertises ``EGL_NV_device_cuda``, else the first that is not a software rasteriser,
else the first; ``ISM_EGL_DEVICE`` names one by index; ``ISM_REQUIRE_GPU=1`` refuses a software
device), asks glcontext for a headless EGL context on it, checks the version and the features the
passes need, and fails with a message that names the system packages to install.
:func:`describe_context` reports what was picked (vendor, renderer, index, the devices seen).

``python -m renderer.core.gl`` prints the EGL devices and the choice as JSON without creating a
context (it needs neither moderngl nor numpy); ``--context`` also creates one and describes it.
"""

from __future__ import annotations

import ctypes
import json
import logging
import os
import sys
import weakref
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import moderngl

log = logging.getLogger(__name__)

REQUIRED_GL_VERSION = 430  # compute shaders, SSBOs, image load/store
MESA_EGL_PACKAGES = "libegl1 libgl1 libegl-mesa0 libgl1-mesa-dri libgles2"
LIBEGL = "libEGL.so.1"
# GL entry points: glvnd's libGL needs libGLX and libX11; libOpenGL (glvnd, no GLX) serves where they lack.
LIBGL_CANDIDATES = ("libGL.so.1", "libOpenGL.so.0")
SOFTWARE_RENDERERS = ("llvmpipe", "softpipe", "swrast")

# EGL enums (EGL_EXT_device_query, _drm, _drm_render_node, _query_name; EGL_NV_device_cuda).
EGL_VENDOR, EGL_EXTENSIONS = 0x3053, 0x3055
EGL_DRM_DEVICE_FILE_EXT, EGL_DRM_RENDER_NODE_FILE_EXT = 0x3233, 0x3377
EGL_RENDERER_EXT, EGL_CUDA_DEVICE_NV = 0x335F, 0x323A
CUDA_EXTENSION, SOFTWARE_EXTENSION = "EGL_NV_device_cuda", "EGL_MESA_device_software"


class GLContextError(RuntimeError):
    """No usable OpenGL context could be created."""


@dataclass(frozen=True)
class EglDevice:
    """One EGL device as glvnd lists it; `index` is glcontext's ``device_index`` for it."""

    index: int
    extensions: tuple[str, ...] = ()
    drm_file: str | None = None
    vendor: str | None = None  # EGL_EXT_device_query_name, where the driver has it
    renderer: str | None = None
    cuda_device: int | None = None

    @property
    def kind(self) -> str:
        if CUDA_EXTENSION in self.extensions:
            return "cuda"
        return "software" if SOFTWARE_EXTENSION in self.extensions else "hardware"

    def as_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"index": self.index, "kind": self.kind}
        for key in ("drm_file", "vendor", "renderer", "cuda_device"):
            if getattr(self, key) is not None:
                out[key] = getattr(self, key)
        return out


@dataclass(frozen=True)
class DeviceChoice:
    index: int
    reason: str


def _string(value: bytes | None) -> str | None:
    return value.decode(errors="replace") if value else None


def egl_devices(libegl: str = LIBEGL) -> list[EglDevice]:
    """The EGL devices in the order glcontext counts them; [] where EGL or its device enumeration is missing.

    It loads the same libEGL as the context (one handle per process), so the indices agree."""
    try:
        egl = ctypes.CDLL(libegl)
    except OSError:
        return []
    egl.eglGetProcAddress.restype = ctypes.c_void_p
    egl.eglGetProcAddress.argtypes = [ctypes.c_char_p]
    egl.eglQueryString.restype = ctypes.c_char_p
    egl.eglQueryString.argtypes = [ctypes.c_void_p, ctypes.c_int]
    client = (egl.eglQueryString(None, EGL_EXTENSIONS) or b"").decode().split()
    if "EGL_EXT_device_enumeration" not in client and "EGL_EXT_device_base" not in client:
        return []
    addresses = [egl.eglGetProcAddress(name) for name in (
        b"eglQueryDevicesEXT", b"eglQueryDeviceStringEXT", b"eglQueryDeviceAttribEXT")]
    if not all(addresses):
        return []
    query_devices = ctypes.CFUNCTYPE(ctypes.c_uint, ctypes.c_int, ctypes.POINTER(ctypes.c_void_p),
                                     ctypes.POINTER(ctypes.c_int))(addresses[0])
    query_string = ctypes.CFUNCTYPE(ctypes.c_char_p, ctypes.c_void_p, ctypes.c_int)(addresses[1])
    query_attrib = ctypes.CFUNCTYPE(ctypes.c_uint, ctypes.c_void_p, ctypes.c_int,
                                    ctypes.POINTER(ctypes.c_ssize_t))(addresses[2])
    count = ctypes.c_int(0)
    if not query_devices(0, None, ctypes.byref(count)) or count.value <= 0:
        return []
    handles = (ctypes.c_void_p * count.value)()
    if not query_devices(count.value, handles, ctypes.byref(count)):
        return []
    devices = []
    for index, handle in enumerate(handles[:count.value]):
        extensions = tuple((query_string(handle, EGL_EXTENSIONS) or b"").decode().split())
        drm = None
        if "EGL_EXT_device_drm" in extensions:
            drm = _string(query_string(handle, EGL_DRM_DEVICE_FILE_EXT))
        if drm is None and "EGL_EXT_device_drm_render_node" in extensions:
            drm = _string(query_string(handle, EGL_DRM_RENDER_NODE_FILE_EXT))
        vendor = renderer = None
        if "EGL_EXT_device_query_name" in extensions:
            vendor = _string(query_string(handle, EGL_VENDOR))
            renderer = _string(query_string(handle, EGL_RENDERER_EXT))
        cuda = None
        value = ctypes.c_ssize_t(-1)
        if CUDA_EXTENSION in extensions and query_attrib(handle, EGL_CUDA_DEVICE_NV, ctypes.byref(value)):
            cuda = int(value.value)
        devices.append(EglDevice(index, extensions, drm, vendor, renderer, cuda))
    return devices


def _truthy(value: str | None) -> bool:
    return (value or "").strip().lower() in ("1", "true", "yes", "on")


def requested_device(environ: Mapping[str, str] = os.environ) -> int | None:
    """The index `ISM_EGL_DEVICE` names (or glcontext's own `GLCONTEXT_DEVICE_INDEX`); None: choose."""
    values = {}
    for name in ("ISM_EGL_DEVICE", "GLCONTEXT_DEVICE_INDEX"):
        text = environ.get(name, "").strip()
        if text and text.lower() != "auto":
            try:
                values[name] = int(text)
            except ValueError:
                raise GLContextError(
                    f"{name} must be an EGL device index (0, 1, ...) or auto, not {text[:20]!r}") from None
            if values[name] < 0:
                raise GLContextError(f"{name} must be an EGL device index (0, 1, ...), not {values[name]}")
    if len(set(values.values())) > 1:
        # glcontext reads GLCONTEXT_DEVICE_INDEX itself and it wins over the index passed to it.
        raise GLContextError(f"ISM_EGL_DEVICE={values['ISM_EGL_DEVICE']} and GLCONTEXT_DEVICE_INDEX="
                             f"{values['GLCONTEXT_DEVICE_INDEX']} disagree: set one")
    return next(iter(values.values()), None)


def summarize(devices: Sequence[EglDevice]) -> str:
    """`0 cuda (/dev/dri/card1), 1 software` for messages and logs."""
    if not devices:
        return "none listed"
    return ", ".join(f"{d.index} {d.kind}" + (f" ({d.renderer or d.drm_file})" if d.renderer or d.drm_file else "")
                     for d in devices)


def gpu_devices(devices: Sequence[EglDevice]) -> list[EglDevice]:
    """The GPUs to put one worker on each: the CUDA (NVIDIA) devices when any is listed, else those
    that are not software rasterisers. Beside NVIDIA's own device, Mesa lists one for the render node
    nvidia-drm makes, with no Mesa driver behind it (eglInitialize fails there, or it falls back to
    software), so the other hardware devices are left out then."""
    cuda = [d for d in devices if d.kind == "cuda"]
    return cuda or [d for d in devices if d.kind != "software"]


def choose_device(devices: Sequence[EglDevice], requested: int | None = None,
                  require_gpu: bool = False) -> DeviceChoice:
    """The device to create the context on: `requested` if given, else the first CUDA (NVIDIA) device,
    else the first that is not a software rasteriser, else the first. With `require_gpu`, a software
    device is refused. An empty list (no enumeration) gives index 0 and leaves the check to the context."""
    if requested is not None:
        if devices and requested >= len(devices):
            raise GLContextError(f"ISM_EGL_DEVICE={requested}, but EGL lists {len(devices)} device(s): "
                                 f"{summarize(devices)}")
        choice = DeviceChoice(requested, "ISM_EGL_DEVICE")
    elif not devices:
        choice = DeviceChoice(0, "EGL lists no devices: glcontext's default")
    else:
        cuda = [d for d in devices if d.kind == "cuda"]
        hardware = [d for d in devices if d.kind != "software"]
        if cuda:
            choice = DeviceChoice(cuda[0].index, f"the first with {CUDA_EXTENSION}")
        elif hardware:
            choice = DeviceChoice(hardware[0].index, "the first that is not a software rasteriser")
        else:
            choice = DeviceChoice(devices[0].index, "the first (all are software rasterisers)")
    chosen = devices[choice.index] if devices else None
    if require_gpu and chosen is not None and chosen.kind == "software":
        raise GLContextError(f"ISM_REQUIRE_GPU=1, but EGL device {choice.index} is a software rasteriser "
                             f"(devices: {summarize(devices)}); is the GPU driver's EGL vendor file registered "
                             "(__EGL_VENDOR_LIBRARY_FILENAMES=.../10_nvidia.json)?")
    return choice


def _loadable_libgl() -> str:
    for name in LIBGL_CANDIDATES:
        try:
            ctypes.CDLL(name)
        except OSError:
            continue
        return name
    return LIBGL_CANDIDATES[0]  # glcontext then names it in its error


_CHOICES: weakref.WeakKeyDictionary[Any, dict[str, Any]] = weakref.WeakKeyDictionary()


def create_context(environ: Mapping[str, str] = os.environ) -> moderngl.Context:
    """Create a standalone headless OpenGL context through EGL, on the device :func:`choose_device` picks.

    Returns
    -------
    moderngl.Context
        A core-profile context of at least OpenGL 4.3.
    """
    import moderngl

    from renderer.core.memory import keep_freed_memory

    keep_freed_memory()  # the process that renders: its frame-sized arrays stay mapped (core/memory.py)
    devices = egl_devices()
    require_gpu = _truthy(environ.get("ISM_REQUIRE_GPU"))
    choice = choose_device(devices, requested_device(environ), require_gpu)
    libgl = _loadable_libgl()
    try:
        # The versioned sonames: runtime-only systems (containers, driver installs) have no libGL.so.
        ctx = moderngl.create_context(standalone=True, backend="egl", require=REQUIRED_GL_VERSION, libgl=libgl,
                                      libegl=LIBEGL, device_index=choice.index)
    except Exception as exc:  # moderngl raises bare Exceptions from the loader
        raise GLContextError(
            f"could not create a headless EGL OpenGL {REQUIRED_GL_VERSION // 100}."
            f"{REQUIRED_GL_VERSION % 100 // 10} context on EGL device {choice.index} ({exc}; devices: "
            f"{summarize(devices)}). On Debian/Ubuntu install Mesa's EGL: apt-get install -y {MESA_EGL_PACKAGES}; "
            "on an NVIDIA machine the driver's EGL (libnvidia-egl, glvnd's libEGL) must be present."
        ) from exc
    if ctx.version_code < REQUIRED_GL_VERSION:
        version = ctx.info.get("GL_VERSION")
        ctx.release()
        raise GLContextError(f"OpenGL {version} is too old: the renderer needs 4.3 (compute shaders)")
    renderer = str(ctx.info["GL_RENDERER"])
    if require_gpu and is_software(renderer):
        ctx.release()
        raise GLContextError(f"ISM_REQUIRE_GPU=1, but EGL device {choice.index} renders with {renderer} "
                             f"(devices: {summarize(devices)})")
    _CHOICES[ctx] = {"index": choice.index, "chosen_by": choice.reason,
                     "devices": [d.as_dict() for d in devices]}
    chosen = devices[choice.index] if devices else None
    if chosen is not None and chosen.kind == "software" and any(d.kind != "software" for d in devices):
        log.warning("GL context on software EGL device %d (%s) although EGL lists %s", choice.index,
                    renderer, summarize(devices))
    log.info("GL context: %s, %s on EGL device %d (%s; devices: %s)", renderer, ctx.info["GL_VERSION"],
             choice.index, choice.reason, summarize(devices))
    return ctx


def is_software(gl_renderer: str) -> bool:
    """True for Mesa's CPU rasterisers (llvmpipe, softpipe, swrast)."""
    return any(name in gl_renderer.lower() for name in SOFTWARE_RENDERERS)


def describe_context(ctx: moderngl.Context) -> dict[str, Any]:
    """What the context runs on, for logs, benchmarks, reports and /api/health: the GL vendor, renderer
    and version strings, the EGL device index and why it was chosen, and the EGL devices seen."""
    described: dict[str, Any] = {"vendor": str(ctx.info["GL_VENDOR"]), "renderer": str(ctx.info["GL_RENDERER"]),
                                 "version": str(ctx.info["GL_VERSION"])}
    described.update(_CHOICES.get(ctx, {"index": None, "chosen_by": "a context made elsewhere", "devices": []}))
    return described


def check_gl_error(ctx: moderngl.Context, where: str) -> None:
    """Raise if the GL error flag is set; `where` says which step left it."""
    error = ctx.error
    if error != "GL_NO_ERROR":
        raise RuntimeError(f"OpenGL error after {where}: {error}")


def set_uniforms(program: Any, **values: Any) -> None:
    """Set the uniforms a program has; names the compiler optimised away are skipped.

    A (4, 4) array is a row-major matrix (written column-major for GLSL), another array a vector;
    bytes are written as they are (a uniform array, packed to its full declared length), as far as
    the program kept the array: a shader that reads only its first elements (a loop over lights with
    constant bounds, unrolled) has a shorter one.
    """
    import numpy as np  # here, not at the top: `python -m renderer.core.gl` runs without numpy

    from renderer.maths import gl_matrix

    for name, value in values.items():
        # moderngl's Program has no __contains__: `name in program` walks every member through a
        # generator, about 3% of a Sponza light-drag preview (100.0 -> 97.1 ms with get()).
        uniform = program.get(name, None)
        if uniform is None:
            continue
        if isinstance(value, bytes):
            if len(value) % uniform.element_size:  # packed for another type: refuse, never cut
                raise ValueError(f"{name}: {len(value)} bytes are no whole number of {uniform.element_size}-byte "
                                 "elements")
            uniform.write(value[:uniform.array_length * uniform.element_size])
        elif isinstance(value, np.ndarray) and value.shape == (4, 4):
            uniform.write(gl_matrix(value))
        elif isinstance(value, np.ndarray):
            uniform.value = tuple(float(v) for v in value)
        else:
            uniform.value = value


def bind_textures(program: Any, textures: dict[str, moderngl.Texture], first_unit: int = 0) -> None:
    """Bind sampler uniforms by name to consecutive texture units."""
    for unit, (name, texture) in enumerate(textures.items(), start=first_unit):
        uniform = program.get(name, None)
        if uniform is not None:
            texture.use(unit)
            uniform.value = unit


def main(argv: Sequence[str] | None = None) -> int:
    """Print the EGL devices and the one a context would use, as JSON; `--context` creates it too."""
    args = list(sys.argv[1:] if argv is None else argv)
    devices = egl_devices()
    report: dict[str, Any] = {"devices": [d.as_dict() for d in devices]}
    try:
        choice = choose_device(devices, requested_device(), _truthy(os.environ.get("ISM_REQUIRE_GPU")))
        report.update(index=choice.index, chosen_by=choice.reason)
        if "--context" in args:
            ctx = create_context()
            report = describe_context(ctx)
            ctx.release()
    except GLContextError as exc:
        report["error"] = str(exc)
    print(json.dumps(report, indent=1))
    return 1 if "error" in report else 0


if __name__ == "__main__":
    sys.exit(main())

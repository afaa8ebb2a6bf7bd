"""EGL device selection (renderer/core/gl.py): the choice on made-up device lists, the environment's
overrides, and on this machine the real enumeration, the context on the chosen device and its report."""

from __future__ import annotations

import ctypes
import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from renderer.core import gl
from renderer.core.gl import (
    CUDA_EXTENSION,
    SOFTWARE_EXTENSION,
    EglDevice,
    GLContextError,
    choose_device,
    gpu_devices,
    requested_device,
)

ROOT = Path(__file__).resolve().parent.parent
CUDA = (CUDA_EXTENSION, "EGL_EXT_device_drm")
SOFTWARE = (SOFTWARE_EXTENSION, "EGL_EXT_device_drm_render_node")
HARDWARE = ("EGL_EXT_device_drm",)


def devices(*kinds: tuple[str, ...]) -> list[EglDevice]:
    return [EglDevice(index, extensions) for index, extensions in enumerate(kinds)]


def test_a_cuda_device_wins_wherever_it_is_listed():
    assert choose_device(devices(SOFTWARE, CUDA)).index == 1
    assert choose_device(devices(HARDWARE, SOFTWARE, CUDA, CUDA)).index == 2
    assert CUDA_EXTENSION in choose_device(devices(SOFTWARE, CUDA)).reason


def test_a_clusters_gpus_are_the_cuda_devices_when_there_are_any():
    """Beside NVIDIA's device, Mesa lists one on the same DRM node with no driver behind it."""
    assert [d.index for d in gpu_devices(devices(HARDWARE, CUDA, SOFTWARE, CUDA))] == [1, 3]
    assert [d.index for d in gpu_devices(devices(HARDWARE, SOFTWARE, HARDWARE))] == [0, 2]
    assert gpu_devices(devices(SOFTWARE)) == []


def test_without_cuda_the_first_hardware_device_then_the_first():
    assert choose_device(devices(SOFTWARE, HARDWARE)).index == 1
    assert choose_device(devices(SOFTWARE, SOFTWARE)).index == 0
    assert choose_device([]).index == 0  # no enumeration: glcontext's default, the context decides


def test_a_requested_index_is_taken_as_it_is_and_checked_against_the_list():
    assert choose_device(devices(CUDA, SOFTWARE), requested=1).index == 1
    assert choose_device(devices(CUDA, SOFTWARE), requested=1).reason == "ISM_EGL_DEVICE"
    with pytest.raises(GLContextError, match=r"ISM_EGL_DEVICE=2, but EGL lists 2 device\(s\): 0 cuda, 1 software"):
        choose_device(devices(CUDA, SOFTWARE), requested=2)
    assert choose_device([], requested=3).index == 3  # nothing to check against


def test_require_gpu_refuses_a_software_device_chosen_or_requested():
    with pytest.raises(GLContextError, match="software rasteriser"):
        choose_device(devices(SOFTWARE), require_gpu=True)
    with pytest.raises(GLContextError, match="ISM_REQUIRE_GPU=1"):
        choose_device(devices(CUDA, SOFTWARE), requested=1, require_gpu=True)
    assert choose_device(devices(SOFTWARE, CUDA), require_gpu=True).index == 1
    assert choose_device(devices(HARDWARE), require_gpu=True).index == 0


def test_the_environment_names_a_device_or_leaves_the_choice():
    assert requested_device({}) is None
    assert requested_device({"ISM_EGL_DEVICE": "auto"}) is None
    assert requested_device({"ISM_EGL_DEVICE": " 2 "}) == 2
    assert requested_device({"GLCONTEXT_DEVICE_INDEX": "1"}) == 1  # glcontext's own variable, which it obeys
    assert requested_device({"ISM_EGL_DEVICE": "1", "GLCONTEXT_DEVICE_INDEX": "1"}) == 1
    for bad, message in (("gpu", "or auto, not 'gpu'"), ("-1", "not -1")):
        with pytest.raises(GLContextError, match=message):
            requested_device({"ISM_EGL_DEVICE": bad})
    with pytest.raises(GLContextError, match="disagree"):
        requested_device({"ISM_EGL_DEVICE": "0", "GLCONTEXT_DEVICE_INDEX": "1"})


def test_a_device_reports_its_kind_and_what_the_driver_names():
    device = EglDevice(1, CUDA, drm_file="/dev/dri/card1", renderer="NVIDIA H100", cuda_device=0)
    assert device.as_dict() == {"index": 1, "kind": "cuda", "drm_file": "/dev/dri/card1",
                                "renderer": "NVIDIA H100", "cuda_device": 0}
    assert EglDevice(0, SOFTWARE).as_dict() == {"index": 0, "kind": "software"}
    assert gl.summarize([device, EglDevice(0, SOFTWARE)]) == "1 cuda (NVIDIA H100), 0 software"


# -- this machine's EGL ----------------------------------------------------------------------------------
def test_this_machine_lists_its_egl_devices_in_order():
    listed = gl.egl_devices()
    assert listed, "EGL lists no device (is glvnd's libEGL with EGL_EXT_device_enumeration installed?)"
    assert [d.index for d in listed] == list(range(len(listed)))
    assert gl.egl_devices("libEGL-that-does-not-exist.so.1") == []


def test_the_renderer_reports_the_device_it_chose(renderer):
    device = renderer.device
    assert {"vendor", "renderer", "version", "index", "chosen_by", "devices"} <= set(device)
    assert device["devices"] == [d.as_dict() for d in gl.egl_devices()]
    assert device["index"] == choose_device(gl.egl_devices(), requested_device()).index
    assert device["renderer"] and device["vendor"]


def in_a_process(code: str) -> subprocess.CompletedProcess:
    """Run `code` in a fresh interpreter: a context created here would become the current one and leave the
    session's renderer drawing into a released context."""
    prelude = "import ctypes, pytest\nfrom renderer.core import gl\nfrom renderer.core.gl import GLContextError\n"
    return subprocess.run([sys.executable, "-c", prelude + textwrap.dedent(code)], capture_output=True, text=True,
                          cwd=ROOT, timeout=120)


def check_in_a_process(code: str) -> None:
    result = in_a_process(code)
    assert result.returncode == 0, result.stdout + result.stderr


def test_a_named_device_gets_the_context_and_a_missing_one_a_clear_error():
    check_in_a_process("""
        ctx = gl.create_context({"ISM_EGL_DEVICE": "0"})
        assert gl.describe_context(ctx)["index"] == 0
        assert gl.describe_context(ctx)["chosen_by"] == "ISM_EGL_DEVICE"
        ctx.release()
        with pytest.raises(GLContextError, match="ISM_EGL_DEVICE=99, but EGL lists"):
            gl.create_context({"ISM_EGL_DEVICE": "99"})
    """)


def test_require_gpu_on_a_software_renderer_fails_even_when_egl_lists_nothing():
    if any(d.kind != "software" for d in gl.egl_devices()):
        pytest.skip("this machine has a GPU")
    check_in_a_process("""
        with pytest.raises(GLContextError, match="software rasteriser"):
            gl.create_context({"ISM_REQUIRE_GPU": "1"})
        gl.egl_devices = lambda libegl=gl.LIBEGL: []  # then the GL renderer string decides
        with pytest.raises(GLContextError, match="renders with llvmpipe"):
            gl.create_context({"ISM_REQUIRE_GPU": "1"})
    """)


def test_without_libgl_the_context_takes_glvnds_libopengl():
    try:
        ctypes.CDLL("libOpenGL.so.0")
    except OSError:
        pytest.skip("libOpenGL.so.0 (libopengl0) is not installed")
    check_in_a_process("""
        gl.LIBGL_CANDIDATES = ("libGL-that-does-not-exist.so.1", "libOpenGL.so.0")
        ctx = gl.create_context({})
        buffer = ctx.buffer(b"\\x01\\x02\\x03\\x04")
        assert buffer.read() == b"\\x01\\x02\\x03\\x04" and ctx.error == "GL_NO_ERROR"
        ctx.release()
    """)


def test_the_module_lists_the_devices_without_moderngl_or_numpy():
    blocker = "import sys; sys.modules.update(moderngl=None, numpy=None); import runpy; " \
              "runpy.run_module('renderer.core.gl', run_name='__main__')"
    result = subprocess.run([sys.executable, "-c", blocker], capture_output=True, text=True, cwd=ROOT, timeout=60)
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    assert report["devices"] == [d.as_dict() for d in gl.egl_devices()] and report["index"] >= 0
    result = subprocess.run([sys.executable, "-m", "renderer.core.gl"], capture_output=True, text=True, cwd=ROOT,
                            timeout=60, env={**os.environ, "ISM_EGL_DEVICE": "99"})
    assert result.returncode == 1 and "ISM_EGL_DEVICE=99" in json.loads(result.stdout)["error"]


def test_the_rendering_process_keeps_its_frame_sized_arrays_mapped(renderer):
    """Making the GL context sets glibc's heap thresholds (renderer/core/memory.py): the readback's
    arrays are not faulted in again every frame. Only where the C library is glibc."""
    import platform

    from renderer.core import memory

    if platform.libc_ver()[0] != "glibc":
        pytest.skip("mallopt is glibc's")
    assert memory._done and memory.keep_freed_memory()

"""GPU record layouts and work-group sizes, stated once here and shared with GLSL.

The shader library serves :func:`glsl_header` as the include file ``records.glsl``, so the VPL struct,
its stride and the local sizes a dispatch is computed from cannot drift apart between Python and the
shaders.
"""

from __future__ import annotations

import numpy as np

from renderer.lights import LIGHT_TYPES, MAX_LIGHT_VIEWS, MAX_LIGHTS

# struct Vpl, std430: three vec4s. position.w = 1 for a VPL on geometry (0: an empty stratum),
# normal.xyz unit, flux.rgb the reflected flux Phi_i in W.
VPL_FIELDS = ("position", "normal", "flux")
VPL_FLOATS = 4 * len(VPL_FIELDS)
VPL_STRIDE_BYTES = 4 * VPL_FLOATS
# The same records as an rgba32f texture, a row per VPL and a texel per field (BouncePass writes it
# from the buffer), for the fragment shaders that loop over VPLs: llvmpipe loads a storage buffer in
# a fragment shader lane by lane, a texel fetch as one vector fetch (the gather 3x faster).
VPL_TEXELS = len(VPL_FIELDS)

# Work-group sizes of the compute passes (measured on llvmpipe; see each pass).
ISM_SPLAT_LOCAL_SIZE = 256
PULLPUSH_LOCAL_SIZE = 8  # 8 x 8 invocations, each a 2x2 block
ISM_QUERY_LOCAL_SIZE = 64
POINTS_LOCAL_SIZE = 64

# An ISM atlas word no splat wrote (ism.words: the float bits of depth / scene diagonal, atomicMin'd):
# the bits of -1.0, the atlas' hole value. As an unsigned word it lies above every positive float's
# bits, so any splat replaces it, and the words read as floats are the atlas itself (pullpush.py).
# The splat fills the words with it before it splats.
ISM_EMPTY_WORD = 0xBF800000

# The point cloud's Morton order (renderer/scenes/points.py), searched by the ISM splat: 10 bits per
# axis over the cloud's box, codes (x | y << 1 | z << 2 interleaved) in 30 bits.
MORTON_BITS = 10
MORTON_CELLS = (1 << MORTON_BITS) - 1

def glsl_header() -> str:
    """The source of the generated include ``records.glsl``."""
    members = "\n".join(f"    vec4 {name};" for name in VPL_FIELDS)
    return "\n".join([
        "// Generated from renderer/core/records.py: edit it there.",
        "#ifndef RECORDS_GLSL",
        "#define RECORDS_GLSL",
        f"#define VPL_STRIDE_BYTES {VPL_STRIDE_BYTES}",
        f"#define ISM_SPLAT_LOCAL_SIZE {ISM_SPLAT_LOCAL_SIZE}",
        f"#define PULLPUSH_LOCAL_SIZE {PULLPUSH_LOCAL_SIZE}",
        f"#define ISM_QUERY_LOCAL_SIZE {ISM_QUERY_LOCAL_SIZE}",
        f"#define POINTS_LOCAL_SIZE {POINTS_LOCAL_SIZE}",
        f"#define ISM_EMPTY_WORD {ISM_EMPTY_WORD:#x}u",
        f"#define MORTON_CELLS {MORTON_CELLS}",
        f"#define MAX_LIGHTS {MAX_LIGHTS}",
        f"#define MAX_LIGHT_VIEWS {MAX_LIGHT_VIEWS}",
        *(f"#define LIGHT_{name.upper()} {cls.kind}" for name, cls in LIGHT_TYPES.items()),
        "// One virtual point light: position.w = 1 on geometry, 0 for an empty stratum; flux.rgb in W.",
        "struct Vpl {",
        members,
        "};",
        f"#define VPL_TEXELS {VPL_TEXELS}",
        "// VPL i from the records' texture (renderer/core/records.py: VPL_TEXELS).",
        "Vpl vplFromTexels(sampler2D records, int i) {",
        "    Vpl light;",
        *(f"    light.{name} = texelFetch(records, ivec2({column}, i), 0);" for column, name in enumerate(VPL_FIELDS)),
        "    return light;",
        "}",
        "#endif",
    ])


def unpack_vpls(data: bytes | np.ndarray) -> dict[str, np.ndarray]:
    """VPL records as arrays: ``position``, ``normal``, ``flux`` (N, 3) float32 and ``valid`` (N,) bool."""
    records = np.frombuffer(data, dtype=np.float32) if isinstance(data, bytes) else np.asarray(data, np.float32)
    records = records.reshape(-1, VPL_FLOATS)
    out = {name: records[:, 4 * i:4 * i + 3] for i, name in enumerate(VPL_FIELDS)}
    out["valid"] = records[:, 3] > 0
    return out


def pack_vpls(position: np.ndarray, normal: np.ndarray, flux: np.ndarray, valid: np.ndarray | None = None) -> bytes:
    """The bytes of VPL records, the inverse of :func:`unpack_vpls` ((N, 3) arrays)."""
    count = len(position)
    records = np.zeros((count, VPL_FLOATS), dtype=np.float32)
    for i, values in enumerate((position, normal, flux)):
        records[:, 4 * i:4 * i + 3] = values
    records[:, 3] = 1.0 if valid is None else np.asarray(valid, dtype=np.float32)
    return records.tobytes()

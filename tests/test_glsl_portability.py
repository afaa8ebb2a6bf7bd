"""GLSL that NVIDIA's stricter compiler takes as Mesa does: no variable or parameter named after a built-in
function or a reserved word (a local `step` hides step(); `sample` is a keyword in GLSL 4)."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
_BUILTIN_NAMES = """
abs sign floor ceil fract mod min max clamp mix step smoothstep pow exp exp2 log log2 sqrt inversesqrt length
distance dot cross normalize reflect refract faceforward sin cos tan asin acos atan radians degrees round trunc
roundEven isnan isinf texture texelFetch textureSize textureLod imageLoad imageStore imageSize any all not equal
notEqual lessThan lessThanEqual greaterThan greaterThanEqual transpose inverse determinant barrier fma
floatBitsToUint uintBitsToFloat atomicMin atomicMax atomicAdd bitCount findLSB findMSB
"""
_RESERVED_NAMES = "sample patch subroutine input output filter active common partition half fixed"
BUILTINS, RESERVED = set(_BUILTIN_NAMES.split()), set(_RESERVED_NAMES.split())
DECLARATION = re.compile(r"\b(?:const\s+|in\s+|out\s+|inout\s+)?(?:float|int|uint|bool|[iuvb]?vec[234]|mat[234])"
                         r"\s+(\w+)\s*(?=[=;,\[)])")


def declared_names(source: str) -> list[tuple[int, str]]:
    names = []
    for number, line in enumerate(source.splitlines(), start=1):
        names += [(number, m.group(1)) for m in DECLARATION.finditer(line.split("//")[0])]
    return names


def test_the_checker_finds_a_shadowed_builtin():
    found = [name for _, name in declared_names("ivec2 step = q * 2 - 1;\nvec4 f(float sample) {}\nfloat d;")]
    assert found == ["step", "sample", "d"]


def test_no_shader_names_a_variable_after_a_builtin_or_a_reserved_word():
    offenders = [f"{path.name}:{number} {name}" for path in sorted((ROOT / "shaders").iterdir()) if path.is_file()
                 for number, name in declared_names(path.read_text()) if name in BUILTINS | RESERVED]
    assert not offenders, offenders


def test_present_names_every_view_mapping_and_tone_map_by_its_table():
    # present.frag compares uMode and uToneMap with the tables' generated names, never with numbers.
    import re

    from renderer.passes.present import PRESENT_DEFINES, TONE_MAP_CODES
    from renderer.request import TONE_MAPS

    assert set(TONE_MAP_CODES) == set(TONE_MAPS)
    source = re.sub(r"//.*", "", (ROOT / "shaders" / "present.frag").read_text())  # the code, not its comments
    assert not re.search(r"(uMode|uToneMap) == \d", source)
    used = set(re.findall(r"\b(?:MAPPING|TONE_MAP)_[A-Z_]+\b", source))
    assert used and used <= set(PRESENT_DEFINES)

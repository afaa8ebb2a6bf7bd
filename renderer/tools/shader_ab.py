"""One pass's shaders against variants of them, in one process (``python -m renderer.tools.shader_ab``).

Renders one frame of the request, then reruns only the named pass with the programs built from each
shader folder in turn (a copy of ``shaders/`` with one change is a variant), round after round, timing
each around glFinish. The rest of the frame stays as it was, and the machine's drift falls on every
variant alike: on the 2-core CI machine a pass's median repeats to about 1%, where whole frames run
minutes apart drift by 15-20%. That is how the shadow lookup's early return was found to cost 4-5 ms
of the 19 ms present pass (docs/bench-llvmpipe.md).

    cp -r shaders /tmp/variant && $EDITOR /tmp/variant/direct.glsl
    python -m renderer.tools.shader_ab --pass present shaders /tmp/variant
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from renderer.core.shaders import ShaderError
from renderer.errors import RequestError
from renderer.request import RenderRequest, parse_request


def _holds_programs(value: Any) -> bool:
    import moderngl

    if isinstance(value, (moderngl.Program, moderngl.ComputeShader, moderngl.VertexArray)):
        return True
    if isinstance(value, dict):
        value = list(value.values())
    return isinstance(value, (list, tuple)) and any(_holds_programs(item) for item in value)


def program_attributes(render_pass: Any) -> dict[str, Any]:
    """The pass's attributes that hold its programs, compute shaders and vertex arrays (alone, or in a
    list, tuple or dict), as its setup made them: what is swapped between the variants."""
    return {name: value for name, value in vars(render_pass).items() if _holds_programs(value)}


def compare_shaders(request: RenderRequest, pass_name: str, folders: Sequence[Path], rounds: int = 12,
                    repeats: int = 3) -> dict[str, list[float]]:
    """Milliseconds of `pass_name` with the shaders of each folder, `rounds` each, alternated. It makes
    (and releases) a GL context of its own: run it where no other context is in use (the CLI)."""
    from renderer.renderer import Renderer

    renderer = Renderer(timing="finish")
    try:
        renderer.render(request)
        pipeline, frame = renderer.pipeline, renderer.last_frame
        assert pipeline is not None and frame is not None
        ran = [p for p in pipeline.passes if p.name == pass_name]
        if not ran:
            raise ValueError(f"the request's pipeline has no pass {pass_name!r}: "
                             f"{', '.join(p.name for p in pipeline.passes)}")
        render_pass, library = ran[0], renderer.shaders
        programs = {}
        for folder in folders:
            library.directory = Path(folder)
            library._programs.clear()  # built again from this folder's files
            render_pass.setup(pipeline.gpu, frame.layout, pipeline.resources)
            programs[str(folder)] = program_attributes(render_pass)
        times: dict[str, list[float]] = {str(folder): [] for folder in folders}
        for _ in range(rounds):
            for folder, attributes in programs.items():
                for name, value in attributes.items():
                    setattr(render_pass, name, value)
                renderer.ctx.finish()
                start = time.perf_counter()
                for _ in range(repeats):
                    render_pass.execute(frame, pipeline.resources)
                renderer.ctx.finish()
                times[folder].append((time.perf_counter() - start) / repeats * 1e3)
        return times
    finally:
        renderer.release()


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m renderer.tools.shader_ab", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("folders", nargs="+", type=Path, help="shader folders: shaders/ and its variants")
    parser.add_argument("--pass", dest="pass_name", required=True, help="the pass to rerun (e.g. present)")
    parser.add_argument("--request", default="{}", help='the frame\'s request as JSON (default: 512x512, '
                                                        '256 VPLs, the built-in box)')
    parser.add_argument("--rounds", type=int, default=12)
    args = parser.parse_args(argv)
    for folder in args.folders:
        if not (folder / "common.glsl").is_file():
            parser.error(f"{folder} is not a shader folder (no common.glsl)")
    if not 1 <= args.rounds <= 1000:
        parser.error("--rounds must be 1 to 1000")
    try:
        fields = json.loads(args.request)
        if not isinstance(fields, dict):
            raise ValueError("must be a JSON object")
        request = parse_request({"width": 512, "height": 512, "vpl_count": 256, **fields})
    except (ValueError, RequestError) as exc:  # JSONDecodeError is a ValueError
        parser.error(f"--request: {exc}")
    try:
        times = compare_shaders(request, args.pass_name, args.folders, args.rounds)
    except (ValueError, ShaderError) as exc:  # no such pass, or a variant that does not compile
        raise SystemExit(f"shader_ab: {exc}") from None
    first = statistics.median(times[str(args.folders[0])])
    for folder, values in times.items():
        median = statistics.median(values)
        print(f"{folder}: {args.pass_name} median {median:.2f} ms, min {min(values):.2f} ms "
              f"({median / first:.2f}x the first)")


if __name__ == "__main__":
    main()

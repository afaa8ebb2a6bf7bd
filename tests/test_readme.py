"""Every curl example of the README, exactly as written (only the port changed), against a live server."""

from __future__ import annotations

import io
import json
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from conftest import LiveServer
from PIL import Image

from renderer.scenes import SCENES_DIR

README = Path(__file__).resolve().parent.parent / "README.md"


def curl_examples() -> list[str]:
    """The README's curl commands, continuation lines joined, comments dropped."""
    commands = []
    for block in re.findall(r"```bash\n(.*?)```", README.read_text(), flags=re.S):
        for command in block.replace("\\\n", " ").splitlines():
            command = re.sub(r"\s+#.*$", "", command).strip()
            if command.startswith("curl "):
                commands.append(command)
    return commands


@pytest.fixture(scope="module")
def server():
    live = LiveServer()
    yield live
    live.stop()


def test_the_readme_has_curl_examples():
    assert len(curl_examples()) >= 3


@pytest.mark.skipif(shutil.which("curl") is None, reason="curl is not installed")
@pytest.mark.parametrize("command", curl_examples())
def test_readme_curl_example_runs(server, command, tmp_path):
    if "sibenik" in command:
        assert (SCENES_DIR / "sibenik" / "sibenik.obj").is_file(), "the Sibenik scene is missing from scenes/"
    done = subprocess.run(command.replace("localhost:8000", f"127.0.0.1:{server.port}"), shell=True, cwd=tmp_path,
                          capture_output=True, timeout=300)
    assert done.returncode == 0, done.stderr
    output = re.search(r"-o (\S+)", command)
    if output is None:
        json.loads(done.stdout)  # a JSON reply, not an error page
        return
    data = (tmp_path / output.group(1)).read_bytes()
    if output.group(1).endswith(".png"):
        assert Image.open(io.BytesIO(data)).format == "PNG", data[:200]
    else:
        image = np.load(io.BytesIO(data))
        assert image.ndim == 3 and image.shape[2] == 3 and image.dtype == np.float32


def test_nothing_refers_to_the_folder_outside_the_project():
    """The project carries its scenes and cites its sources: no path into a sibling folder."""
    root = README.parent
    files = [root / name for name in ("README.md", "compose.yaml", "Dockerfile")]
    files += [p for folder in ("renderer", "server", "scripts", "tests", "web", "deploy") if (root / folder).is_dir()
              for p in (root / folder).rglob("*") if p.suffix in (".py", ".sh", ".js", ".html", ".yaml", ".cfg")]
    sibling = "../" + "shared"
    assert not [str(p.relative_to(root)) for p in files if sibling in p.read_text(errors="replace")]


def test_the_readme_request_table_is_the_field_table():
    """One field table: the README's request table is what `python -m renderer fields` prints."""
    from renderer.request import describe_fields

    table, text = describe_fields(), README.read_text()
    # On a mismatch, the rows to paste (python -m renderer fields prints the table), not two long strings.
    stale = [row for row in table.splitlines() if row not in text]
    assert not stale, "README rows differ from `python -m renderer fields`:\n" + "\n".join(stale)
    assert table in text, "the rows are all there, but not as one table in this order"


def test_the_render_command_has_a_flag_for_every_field_and_the_readme_its_extra_ones():
    """The CLI's flags come from the field table (one per field, overriding it) and the README names
    the flags that are no field's (--size, --timing, the short spellings)."""
    import re

    from renderer.__main__ import build_parser
    from renderer.request import FIELDS

    subparsers = next(a for a in build_parser()._actions if a.__class__.__name__ == "_SubParsersAction")
    actions = subparsers.choices["render"]._actions
    assert {a.dest for a in actions if a.option_strings} >= set(FIELDS)
    own = {f"--{name.replace('_', '-')}" for name in FIELDS}
    extra = {option for action in actions for option in action.option_strings
             if option.startswith("--") and option not in own | {"--help", "--output"}}
    text = README.read_text()
    listed = set(re.findall(r"--[a-z][a-z-]*", text[text.index("## Rendering from the command line"):
                                                   text.index("## The render request")]))
    assert extra and extra <= listed, sorted(extra - listed)


def test_the_readme_names_every_stream_control_and_page_panel():
    """The stream's table of controls and the page's panels each have a home the README points to; a row
    or a panel added there must be documented too."""
    import re

    from server.stream.controls import CONTROLS, STREAM_FIELDS

    text = README.read_text()
    stream = text[text.index("### WebSocket `/api/stream`"):]
    assert [key for key in CONTROLS if key not in STREAM_FIELDS and f'"{key}"' not in stream] == []
    panels = re.findall(r'data-panel="([a-z_]+)"', (README.parent / "web" / "index.html").read_text())
    assert panels and [name for name in panels if f"`{name}`" not in text] == []

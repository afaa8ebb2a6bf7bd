"""``bench --baseline REV``: every bench row also measured on commit REV, in the same run, so a speed
claim is a ratio taken back to back on one machine (whose speed drifts by 1.5x within minutes here).

REV is checked out into a temporary git worktree. For each row, REV's own bench measures the row in a
child process (its ``renderer/tools/bench.py``, or ``renderer/bench.py`` in older trees), then this
tree measures it here, so the two alternate row by row and the drift falls on both alike. Only the
options REV's bench knows are passed on, and each tree picks its own defaults for what the command
leaves open (interleave, gather scale): the table shows both. A tree without ``--motion`` renders
its one request over and over (6a9f17c: every pass every frame), whatever this tree's motion is; the
table says which passes ran.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

REPO_ROOT = Path(__file__).resolve().parents[2]
ROW_TIMEOUT_S = 1800  # one row of the oldest trees: 2048 VPLs at 800x800, 5 frames, well under this


@contextmanager
def worktree(rev: str) -> Iterator[Path]:
    """A detached worktree of `rev` in a temporary folder, removed afterwards."""
    folder = Path(tempfile.mkdtemp(prefix="ism-baseline-"))
    path = folder / "tree"
    run = subprocess.run(["git", "-C", str(REPO_ROOT), "worktree", "add", "--detach", str(path), rev],
                         capture_output=True, text=True)
    if run.returncode != 0:
        folder.rmdir()
        raise ValueError(f"--baseline {rev}: {run.stderr.strip() or 'git worktree add failed'}")
    try:
        yield path
    finally:
        subprocess.run(["git", "-C", str(REPO_ROOT), "worktree", "remove", "--force", str(path)],
                       capture_output=True)
        shutil.rmtree(folder, ignore_errors=True)
        subprocess.run(["git", "-C", str(REPO_ROOT), "worktree", "prune"], capture_output=True)


class BaselineBench:
    """REV's bench in `tree`, asked one row at a time."""

    def __init__(self, tree: Path, rev: str) -> None:
        self.tree, self.rev = tree, rev
        new = tree / "renderer" / "tools" / "bench.py"
        self.module = "renderer.tools.bench" if new.is_file() else "renderer.bench"
        help_text = subprocess.run([sys.executable, "-m", self.module, "--help"], cwd=tree, env=self._env(),
                                   capture_output=True, text=True, timeout=120).stdout
        if "--frames" not in help_text:
            raise ValueError(f"--baseline {rev}: its bench ({self.module}) did not start")
        self.options = {word for word in help_text.split() if word.startswith("--")}

    def _env(self) -> dict[str, str]:
        # Trees from before the project had scenes/ read them from ISM_SCENES_DIR; give them this one's.
        return {**os.environ, "PYTHONPATH": str(self.tree), "ISM_SCENES_DIR": str(REPO_ROOT / "scenes"),
                "PYTHONUNBUFFERED": "1"}

    @property
    def has_motion(self) -> bool:
        return "--motion" in self.options

    def measure(self, row: Any, args: Any) -> dict[str, Any] | None:
        command = [sys.executable, "-m", self.module, "--scene", row.scene, "--vpls", str(row.vpl_count),
                   "--points", str(row.point_count), "--width", str(args.width), "--height", str(args.height),
                   "--frames", str(args.frames), "--warmup", str(args.warmup)]
        optional = {"--ism-size": args.ism_size, "--points-per-ism": args.points_per_ism,
                    "--interleave": args.interleave, "--indirect-scale": args.indirect_scale, "--motion": args.motion}
        for option, value in optional.items():
            if value is not None and option in self.options:
                command += [option, str(value)]
        with tempfile.TemporaryDirectory() as scratch:
            out = Path(scratch) / "rows.json"
            command += ["--json", str(out), "--out", scratch]
            done = subprocess.run(command, cwd=self.tree, env=self._env(), capture_output=True, text=True,
                                  timeout=ROW_TIMEOUT_S)
            if done.returncode != 0 or not out.is_file():
                tail = (done.stderr or done.stdout).strip().splitlines()[-1:] or ["no output"]
                print(f"baseline {self.rev}: {row.scene} {row.vpl_count} VPLs failed: {tail[0]}", file=sys.stderr)
                return None
            rows = json.loads(out.read_text())["rows"]
        return rows[0] if rows else None


def ratio_table(pairs: list[tuple[dict[str, Any], dict[str, Any] | None]], rev: str, motion_note: str,
                device: str) -> str:
    """This tree's rows against REV's, each ratio this / REV."""
    lines = [f"This tree against {rev}, row by row in one run; {device}. {motion_note}", "",
             "| scene | motion | VPLs | points | k, s | frame ms | k, s at REV | frame ms at REV | ratio |",
             "|---|---|---|---|---|---|---|---|---|"]
    for mine, theirs in pairs:
        cells = [mine["scene"], mine.get("motion", "light"), mine["vpl_count"], mine["point_count"],
                 f"{mine['interleave']}, {mine['indirect_scale']}", f"{mine['frame_ms']:.1f}"]
        if theirs is None:
            cells += ["", "failed", ""]
        else:
            cells += [f"{theirs['interleave']}, {theirs['indirect_scale']}", f"{theirs['frame_ms']:.1f}",
                      f"{mine['frame_ms'] / theirs['frame_ms']:.2f}x"]
        lines.append("| " + " | ".join(str(c) for c in cells) + " |")
    return "\n".join(lines)

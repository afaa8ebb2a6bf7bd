"""The reference's disk cache (renderer/reference.py writes it), bounded: its files are used in LRU
order (a hit touches its file) and the least recently used go once the folder is over its size.

Keys are renderer.reference.cache_key (everything the image depends on); a file is one request's
components (``<key>.npz``) or a final image alone (``<key>-final.npy``, the benchmarks').
"""

from __future__ import annotations

import contextlib
import logging
import os
from pathlib import Path

import numpy as np

from renderer.reference import CACHE_DIR, cache_key
from renderer.request import RenderRequest

log = logging.getLogger(__name__)
SUFFIXES = (".npz", ".npy")


def cache_path(request: RenderRequest, cache_dir: Path = CACHE_DIR) -> Path:
    return cache_dir / f"{cache_key(request)}.npz"


def touch(request: RenderRequest, cache_dir: Path = CACHE_DIR) -> None:
    """Mark the request's cached reference as just used."""
    with contextlib.suppress(OSError):
        os.utime(cache_path(request, cache_dir))


def load_cached(request: RenderRequest, cache_dir: Path) -> dict[str, np.ndarray] | None:
    """The cached components of the request (marked used), or None."""
    path = cache_path(request, cache_dir)
    try:
        with np.load(path) as data:
            components = {name: data[name] for name in data.files}
    except (OSError, ValueError, EOFError):  # not there, or half written by another process
        return None
    touch(request, cache_dir)
    return components


def evict(cache_dir: Path, max_bytes: int) -> list[str]:
    """Remove the least recently used files until the folder holds at most `max_bytes`; their names."""
    entries = []
    with contextlib.suppress(OSError):
        for entry in os.scandir(cache_dir):
            if entry.is_file() and entry.name.endswith(SUFFIXES) and ".tmp." not in entry.name:
                stat = entry.stat()
                entries.append((stat.st_mtime_ns, stat.st_size, entry.path))
    total = sum(size for _, size, _ in entries)
    removed = []
    for _, size, path in sorted(entries):
        if total <= max_bytes:
            break
        with contextlib.suppress(OSError):
            os.remove(path)
            total -= size
            removed.append(Path(path).name)
    if removed:
        log.info("reference cache over %d bytes: removed %d least recently used", max_bytes, len(removed))
    return removed

"""Regenerate the reference images of the image tests (run on llvmpipe, then review the PNGs).

    python scripts/make_references.py
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image

from renderer.renderer import Renderer
from renderer.request import parse_request

REFERENCES = Path(__file__).resolve().parent.parent / "tests" / "references"


def main() -> None:
    REFERENCES.mkdir(parents=True, exist_ok=True)
    renderer = Renderer()
    result = renderer.render(parse_request({"width": 96, "height": 96, "vpl_count": 256}))
    np.save(REFERENCES / "cornell_final_96.npy", result.linear.astype(np.float32))
    Image.fromarray(result.display).save(REFERENCES / "cornell_final_96.png")
    print(f"wrote {REFERENCES}/cornell_final_96.npy ({renderer.device['renderer']})")


if __name__ == "__main__":
    main()

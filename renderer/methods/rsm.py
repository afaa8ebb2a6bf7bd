"""Reflective shadow maps without indirect visibility (Dachsbacher and Stamminger 2005): the ISM
method's passes less the ISMs, every VPL seen by every pixel. The baseline that shows what ISM
visibility adds. (The first version's ``visibility: none``.)
"""

from __future__ import annotations

from renderer.passes.blur import BlurPass
from renderer.passes.bounce import BouncePass
from renderer.passes.compose import ComposePass
from renderer.passes.direct import DirectPass
from renderer.passes.gbuffer import GBufferPass
from renderer.passes.indirect import IndirectPass
from renderer.passes.points import PointsPass
from renderer.passes.present import PresentPass
from renderer.passes.rsm import RsmPass
from renderer.passes.shadow import ShadowPass
from renderer.passes.vpl import VplPass
from renderer.passes.vpl_overlay import VplOverlayPass
from renderer.pipeline import RenderPass

DESCRIPTION = "one-bounce GI from the RSM's VPLs, no indirect visibility"


def build_passes() -> list[RenderPass]:
    passes: list[RenderPass] = [
        GBufferPass(), ShadowPass(), DirectPass(), RsmPass(), PointsPass(), VplPass(),
        BouncePass(visibility=None),
        IndirectPass(visibility=None), BlurPass(), ComposePass(), VplOverlayPass(),
    ]
    return [*passes, PresentPass(passes)]

"""Instant radiosity with exact visibility (Keller 1997): the ISM method's VPLs and gather, each VPL
with a paraboloid shadow map rasterised from the scene's triangles instead of an ISM splatted from
points. The baseline ISMs approximate; the bench shows the cost of exactness next to ISM's.
"""

from __future__ import annotations

from renderer.passes.blur import BlurPass
from renderer.passes.bounce import BouncePass
from renderer.passes.compose import ComposePass
from renderer.passes.direct import DirectPass
from renderer.passes.gbuffer import GBufferPass
from renderer.passes.indirect import IndirectPass
from renderer.passes.ir_shadow import IrShadowPass
from renderer.passes.points import PointsPass
from renderer.passes.present import PresentPass
from renderer.passes.rsm import RsmPass
from renderer.passes.shadow import ShadowPass
from renderer.passes.vpl import VplPass
from renderer.passes.vpl_overlay import VplOverlayPass
from renderer.pipeline import RenderPass

DESCRIPTION = "one-bounce GI, VPL visibility from exact paraboloid shadow maps of the triangles"


def build_passes() -> list[RenderPass]:
    passes: list[RenderPass] = [
        GBufferPass(), ShadowPass(), DirectPass(), RsmPass(), PointsPass(), VplPass(), IrShadowPass(),
        BouncePass(visibility="ir.depth"),
        IndirectPass(visibility="ir.depth"), BlurPass(), ComposePass(), VplOverlayPass(),
    ]
    return [*passes, PresentPass(passes)]

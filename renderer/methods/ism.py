"""Imperfect shadow maps (Ritschel et al. 2008; the thesis): one-bounce GI with ISM visibility.

G-buffer, spot shadow map, direct light; RSM and VPLs; the point cloud splatted into one paraboloid
ISM per VPL (one dispatch) and pull-push; the interleaved gather with ISM lookups, the blur and
composition; the VPL overlay view; presentation.
"""

from __future__ import annotations

from renderer.passes.blur import BlurPass
from renderer.passes.bounce import BouncePass
from renderer.passes.compose import ComposePass
from renderer.passes.direct import DirectPass
from renderer.passes.gbuffer import GBufferPass
from renderer.passes.indirect import IndirectPass
from renderer.passes.ism_splat import IsmSplatPass
from renderer.passes.points import PointsPass
from renderer.passes.present import PresentPass
from renderer.passes.pullpush import PullPushPass
from renderer.passes.rsm import RsmPass
from renderer.passes.shadow import ShadowPass
from renderer.passes.vpl import VplPass
from renderer.passes.vpl_overlay import VplOverlayPass
from renderer.pipeline import RenderPass

DESCRIPTION = "one-bounce GI, VPL visibility from imperfect shadow maps"


def build_passes() -> list[RenderPass]:
    passes: list[RenderPass] = [
        GBufferPass(), ShadowPass(), DirectPass(), RsmPass(), PointsPass(), VplPass(), IsmSplatPass(), PullPushPass(),
        BouncePass(visibility="ism.filled"),
        IndirectPass(visibility="ism.filled"), BlurPass(), ComposePass(), VplOverlayPass(),
    ]
    return [*passes, PresentPass(passes)]

"""The raster GI pass list all GL methods share, and each method's difference from it.

G-buffer, shadow maps, direct light; RSM, point cloud and VPLs; the method's visibility maps (none,
ISMs splatted and pull-pushed, or exact paraboloid shadow maps); later bounce generations; the
interleaved gather, the blur and composition; the VPL overlay view; presentation.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from renderer.core.pipeline import RenderPass
from renderer.passes.blur import BlurPass
from renderer.passes.bounce import BouncePass
from renderer.passes.compose import ComposePass
from renderer.passes.direct import DirectPass
from renderer.passes.gbuffer import DistancePass, GBufferPass
from renderer.passes.indirect import IndirectPass
from renderer.passes.ir_shadow import IrShadowPass
from renderer.passes.ism_splat import IsmSplatPass
from renderer.passes.near_field import NearBinsPass, NearFieldPass
from renderer.passes.points import PointsPass
from renderer.passes.present import PresentPass
from renderer.passes.pullpush import PullPushPass
from renderer.passes.rsm import RsmPass
from renderer.passes.shadow import ShadowPass
from renderer.passes.vpl import VplPass
from renderer.passes.vpl_overlay import VplOverlayPass

if TYPE_CHECKING:
    from renderer.methods.catalog import Method


def build_gi(method: Method, visibility_passes: list[RenderPass]) -> list[RenderPass]:
    """The shared list with `visibility_passes` after the VPLs, the gather testing `method.visibility`."""
    passes: list[RenderPass] = [
        GBufferPass(), DistancePass(), ShadowPass(), DirectPass(), RsmPass(), PointsPass(), VplPass(),
        *visibility_passes, BouncePass(visibility=method.visibility), NearBinsPass(),
        IndirectPass(visibility=method.visibility), NearFieldPass(visibility=method.visibility), BlurPass(),
        ComposePass(), VplOverlayPass(),
    ]
    return [*passes, PresentPass(passes)]


def build_ism(method: Method) -> list[RenderPass]:
    return build_gi(method, [IsmSplatPass(), PullPushPass()])


def build_ir(method: Method) -> list[RenderPass]:
    return build_gi(method, [IrShadowPass()])


def build_rsm(method: Method) -> list[RenderPass]:
    return build_gi(method, [])

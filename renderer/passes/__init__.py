"""The render passes of the ISM pipeline, in execution order (see :func:`build_passes`)."""

from __future__ import annotations

from renderer.passes.blur import BlurPass
from renderer.passes.compose import ComposePass
from renderer.passes.direct import DirectPass
from renderer.passes.gbuffer import GBufferPass
from renderer.passes.indirect import IndirectPass
from renderer.passes.ism_splat import IsmSplatPass
from renderer.passes.present import PresentPass
from renderer.passes.pullpush import PullPushPass
from renderer.passes.rsm import RsmPass
from renderer.passes.shadow import ShadowPass
from renderer.passes.vpl import VplPass
from renderer.passes.vpl_overlay import VplOverlayPass
from renderer.pipeline import RenderPass


def build_passes() -> list[RenderPass]:
    """The method's passes in order: G-buffer, direct light, RSM, VPLs, ISMs, indirect, composition."""
    return [
        GBufferPass(),
        ShadowPass(),
        DirectPass(),
        RsmPass(),
        VplPass(),
        IsmSplatPass(),
        PullPushPass(),
        IndirectPass(),
        BlurPass(),
        ComposePass(),
        VplOverlayPass(),
        PresentPass(),
    ]

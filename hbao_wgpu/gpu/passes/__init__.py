"""The passes, one module and one object each: its shader, its bind-group layouts, its override
constants from the settings, and an `encode` step that records it into a command
encoder under the timestamp slot the renderer hands it.

Bind groups: group 0 is shared.  Every compute pass binds the constants block at
group 0 binding 0 and (where it reads it) the view-z texture at binding 1
(SHARED_BINDINGS, wgsl/common.wgsl); each pass's own resources are in group 1,
declared once in its `bindings` (base.py, Binding): its layout, its bind groups and
its shader's `#include "bindings.wgsl"` lines are all made from that list.  The float textures
the compute passes read per sample (load_r32, load_rg32, load_rgba32: wgsl/reads_*.wgsl)
are bound as sampled or as read-only storage textures, one kind per renderer
(SharedLayouts.reads).  The G-buffer render passes have their bindings at group 0.
"""

from .base import (
    READ_STORAGE,
    SHADER_FORMS,
    SHARED_BINDINGS,
    STORAGE,
    STORE_R32,
    STORE_RGBA32,
    UNFILTERABLE,
    UNIFORM,
    VERTEX_POSITIONS,
    Binding,
    Frame,
    GpuMesh,
    Indirect,
    Pass,
    Pipelines,
    S,
    SharedLayouts,
    _groups,
    _layout,
    forced,
    frame_resource,
    params_buffer,
    record_steps,
    shared_layouts,
    storage_textures,
    texel_reads,
)
from .blur import BlurPass
from .depth_mips import DepthMipsPass
from .downsample import DownsamplePass
from .export import ExportPass
from .gbuffer import GBufferPass
from .hbao import HbaoPass
from .import_depth import ImportDepthPass
from .layer_pair import LayerPairPass
from .layer_probe import LayerProbePass
from .linearize import LinearizeDepthPass
from .normals import NormalsPass
from .peel import PeelPass
from .tiles import HbaoTilesPass, TilesPass, UpsampleTilesPass
from .upsample import UpsamplePass

__all__ = [
    "S",
    "UNFILTERABLE",
    "STORE_R32",
    "STORE_RGBA32",
    "UNIFORM",
    "STORAGE",
    "READ_STORAGE",
    "VERTEX_POSITIONS",
    "SHADER_FORMS",
    "texel_reads",
    "SharedLayouts",
    "GpuMesh",
    "Frame",
    "_groups",
    "Pipelines",
    "Pass",
    "Indirect",
    "record_steps",
    "_layout",
    "storage_textures",
    "shared_layouts",
    "params_buffer",
    "forced",
    "BlurPass",
    "UpsamplePass",
    "DepthMipsPass",
    "DownsamplePass",
    "LayerPairPass",
    "LinearizeDepthPass",
    "NormalsPass",
    "GBufferPass",
    "PeelPass",
    "HbaoPass",
    "LayerProbePass",
    "TilesPass",
    "HbaoTilesPass",
    "UpsampleTilesPass",
    "Binding",
    "SHARED_BINDINGS",
    "frame_resource",
    "ExportPass",
    "ImportDepthPass",
]

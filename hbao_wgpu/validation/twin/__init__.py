"""The NumPy twin of the compute passes: reconstruction, depth linearisation, HBAO
and both blurs, by stage; each module names the gpu/passes/ modules and WGSL files it
mirrors.

Each function reads like the WGSL it checks (same names, same order of
operations) and works in float32 on the same G-buffer and noise texture the GPU
used, so GPU and twin can be compared pixel by pixel.  Vectorised over pixels;
loops only over directions and steps, as the shader does.

Data flow, as on the GPU: the HBAO centre pixel reads the G-buffer (background:
``is_background``, a normal of length < 1/2); :func:`linearize_depth` turns the
G-buffer into one view z per texel, 0 on background; the HBAO samples and both
blurs read that z and treat ``z == 0`` as background (docs/validation.md, "The twin").

Modules: ``base`` (common.wgsl, depth.wgsl), ``gbuffer`` (the peel's invariant),
``depth`` (linearisation, normals, downsample, depth MIPs), ``march`` (the HBAO pass's
set-up and step loop), one module per estimator (``horizon``, ``gtao``, ``sectors``),
``hbao_pass`` (the HBAO pass and the layer probe), ``blur_pass`` (blur and upsample)
and ``frame`` (the passes in order).  The two ``_pass`` modules are named so that they
do not shadow the functions ``hbao`` and ``blur`` the package exports (a test patching
UPSAMPLE_FLAT patches ``blur_pass``, where upsample reads it).  The import and export
passes (gpu/passes/import_depth.py, gpu/passes/export.py) copy the caller's textures
and have no twin.
"""

from .base import HALF_PI, f32, for_image, is_background, is_ortho, pixel_to_ndc, view_pos, view_z
from .blur_pass import UPSAMPLE_FLAT, UPSAMPLE_PLANE, blur, blur_axis, upsample
from .depth import (
    at_ao_resolution,
    depth_mips,
    derive_normals,
    layer2_at_ao_resolution,
    linearize_depth,
    reconstruct,
    sample_texel,
)
from .frame import run, run_guarded
from .gbuffer import peel_violations
from .gtao import gtao_arc, gtao_slice, march_gtao
from .hbao_pass import hbao, layer_share
from .horizon import march_hbao
from .march import (
    K0_MIN,
    dot3,
    fma,
    marching_pixels,
    plane_dir,
    plane_sine,
    point_on,
    ray_at,
    sin_elevation,
    tangent_sines,
    texel_ray,
)

# _Ctx, _steps and _Line are private, but tests build marches from them
# (tests/integration/test_benchmarks_smoke.py, tests/gpu/test_layers.py).
from .march import _Ctx as _Ctx
from .march import _steps as _steps
from .sectors import SECTORS, march_sectors, segment_bins
from .sectors import _Line as _Line

__all__ = [
    "HALF_PI",
    "K0_MIN",
    "SECTORS",
    "UPSAMPLE_FLAT",
    "UPSAMPLE_PLANE",
    "at_ao_resolution",
    "blur",
    "blur_axis",
    "depth_mips",
    "derive_normals",
    "dot3",
    "f32",
    "fma",
    "for_image",
    "gtao_arc",
    "gtao_slice",
    "hbao",
    "is_background",
    "is_ortho",
    "layer2_at_ao_resolution",
    "layer_share",
    "linearize_depth",
    "march_gtao",
    "march_hbao",
    "march_sectors",
    "marching_pixels",
    "peel_violations",
    "pixel_to_ndc",
    "plane_dir",
    "plane_sine",
    "point_on",
    "ray_at",
    "reconstruct",
    "run",
    "run_guarded",
    "sample_texel",
    "segment_bins",
    "sin_elevation",
    "tangent_sines",
    "texel_ray",
    "upsample",
    "view_pos",
    "view_z",
]

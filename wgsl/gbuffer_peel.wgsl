// The G-buffer pass of the second depth layer: wgsl/gbuffer.wgsl with fs_peel
// (the layer-2 G-buffer texel and its view z, as fs_main writes layer 1's).
#include "gbuffer.wgsl"

// Layer 2 (Settings.layers = 2): depth peeling with a minimum separation (Mara,
// McGuire, Nowrouzezahrai and Luebke, "Fast Global Illumination Approximations on
// Deep G-Buffers", HPG 2016).  A fragment survives only where layer 1 has a surface
// and the fragment lies at least peel.min_separation behind it; the z-test then
// keeps the nearest survivor.  Pixels where nothing survives keep the background
// clear value.  Twin check: hbao_wgpu/validation/twin.py peel_violations, guarded by
// tests/gpu/test_layers.py::test_layer_two_is_background_or_behind_layer_one.
struct Peel {
    min_separation: f32,  // view units (params.layer_separation)
};

@group(0) @binding(1) var layer1_z: texture_2d<f32>;  // layer 1's view z (0 = background)
@group(0) @binding(2) var<uniform> peel: Peel;

@fragment
fn fs_peel(in: VertexOut) -> GBufferOut {
    let z1 = textureLoad(layer1_z, vec2<i32>(floor(in.clip.xy)), 0).x;
    if z1 == 0.0 || in.pos_view.z > z1 - peel.min_separation {
        discard;  // nothing in front here, or closer than the separation behind layer 1
    }
    return gbuffer_out(in);
}

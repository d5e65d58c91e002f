// One level of the view-z MIP chain (Settings.depth_mips): texel i of level l is
// texel 2i of level l - 1, so texel i of level l is AO texel i * 2^l (a fixed texel
// of each 2^l block, as wgsl/downsample.wgsl takes one of each block: every value
// is a point on a real surface, where an average across a depth edge is a point on
// none; a background texel stays background).  Level 0 is a copy of the AO
// resolution's view z (gpu/passes.py DepthMipsPass).  The HBAO pass reads far
// samples from coarser levels (hbao.wgsl, load_depth).
// Twin: hbao_wgpu/validation/twin.py, depth_mips().
#include "common.wgsl"

@group(1) @binding(0) var z_prev: texture_2d<f32>;  // level l - 1
@group(1) @binding(1) var z_next: texture_storage_2d<r32float, write>;  // level l

@compute @workgroup_size(WORKGROUP_SIZE, WORKGROUP_SIZE)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let size = textureDimensions(z_next);
    if gid.x >= size.x || gid.y >= size.y {
        return;
    }
    // the chain's level-0 size is a multiple of 2^DEPTH_MIP_LEVELS, so 2i lies inside level l - 1
    let z = textureLoad(z_prev, vec2<i32>(gid.xy * 2u), 0).x;
    textureStore(z_next, vec2<i32>(gid.xy), vec4<f32>(z));
}

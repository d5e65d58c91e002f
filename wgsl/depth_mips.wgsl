// One level of the view-z MIP chain (Settings.depth_mips): texel i of level l is AO
// texel i * 2^l (a fixed texel of each 2^l block, as wgsl/downsample.wgsl takes one of
// each block: every value is a point on a real surface, where an average across a depth
// edge is a point on none; a background texel stays background).  Level 0 is a copy of
// the AO resolution's view z (gpu/passes/ DepthMipsPass).  Every level is read from
// the AO-resolution view z itself, never from the chain it writes; the levels lie side
// by side in one texture (depth_mips_atlas.wgsl).
// The HBAO pass reads far samples from coarser levels (hbao.wgsl, load_depth).
// Twin: hbao_wgpu/validation/twin/depth.py, depth_mips().
#include "common.wgsl"
#include "depth_mips_atlas.wgsl"

override MIP_LEVEL: u32 = 1u;  // the level l this dispatch writes, 1 ..= DEPTH_MIP_LEVELS

#include "bindings.wgsl"

@compute @workgroup_size(WORKGROUP_SIZE, WORKGROUP_SIZE)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let size0 = mip_size0(textureDimensions(atlas));
    let size = size0 >> vec2<u32>(MIP_LEVEL);
    if gid.x >= size.x || gid.y >= size.y {
        return;
    }
    let at = gid.xy << vec2<u32>(MIP_LEVEL);
    // level 0 is padded with zeros beyond the AO resolution's size: background there
    var z = 0.0;
    if all(at < textureDimensions(z_low)) {
        z = textureLoad(z_low, vec2<i32>(at), 0).x;
    }
    textureStore(atlas, vec2<i32>(mip_texel(gid.xy, MIP_LEVEL, size0)), vec4<f32>(z));
}

// Downsampled view z for a lower AO resolution: AO texel i takes the view z of
// full-resolution texel RES_FACTOR * i (one fixed texel of each block, not an
// average: an average across a depth edge is a point on no surface, and the
// fixed texel keeps its own normal, which the HBAO pass reads at the same texel).
// Twin: hbao_wgpu/validation/twin/depth.py, at_ao_resolution() and layer2_at_ao_resolution().
#include "common.wgsl"

#include "bindings.wgsl"

@compute @workgroup_size(WORKGROUP_SIZE, WORKGROUP_SIZE)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let size = textureDimensions(z_low);
    if gid.x >= size.x || gid.y >= size.y {
        return;
    }
    let z = textureLoad(z_full, vec2<i32>(gid.xy * RES_FACTOR), 0).x;
    textureStore(z_low, vec2<i32>(gid.xy), vec4<f32>(z));
}

// Depth linearisation of a G-buffer from elsewhere (Renderer.render_gbuffer_input;
// the G-buffer pass writes its own view z with the same decode_view_z): the
// view-space z of every texel, decoded once from the G-buffer depth, into an
// r32float texture that the HBAO and blur passes sample
// (4 bytes a sample instead of the 16-byte G-buffer texel, and no decode per
// sample).  Background texels get 0 (valid z is <= -near < 0).
// Twin: hbao_wgpu/validation/twin/depth.py, linearize_depth().
#include "common.wgsl"

#include "bindings.wgsl"

@compute @workgroup_size(WORKGROUP_SIZE, WORKGROUP_SIZE)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let px = vec2<i32>(gid.xy);
    if f32(px.x) >= P.width || f32(px.y) >= P.height {
        return;
    }
    let g = textureLoad(gbuf, px, 0);
    var z = 0.0;
    if !is_background(g) {
        z = decode_view_z(g.w, P.p22, P.p23);
    }
    textureStore(z_out, px, vec4<f32>(z));
}

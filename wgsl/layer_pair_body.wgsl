// The layer pair's copy (layer_pair.wgsl, layer_pair_rgba.wgsl declare `pair_out` in
// their format): both layers' view z at the AO resolution in .xy (x: layer 1, y: layer
// 2 as stored, its sign the facing), so the two-layer march (hbao.wgsl, LAYERS = 2)
// makes one texture load per sample where it made two.  Values are copied, not
// changed: the march's output is the same bit for bit (tests/gpu/test_layers.py).
#include "common.wgsl"

@compute @workgroup_size(WORKGROUP_SIZE, WORKGROUP_SIZE)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let size = textureDimensions(pair_out);
    if gid.x >= size.x || gid.y >= size.y {
        return;
    }
    let at = vec2<i32>(gid.xy);
    textureStore(pair_out, at, vec4<f32>(load_r32(zbuf, at), load_r32(z2_low, at), 0.0, 0.0));
}

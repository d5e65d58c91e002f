// Renderer.encode_ao's last pass: the finished AO (r32float, full resolution) into
// the caller's texture; an rgba one gets (ao, ao, ao, 1).  The file that includes
// this one declares `out_tex` with the caller's storage format
// (export_r32float.wgsl, export_rgba16float.wgsl, export_rgba8unorm.wgsl).
#include "params.wgsl"

@compute @workgroup_size(WORKGROUP_SIZE, WORKGROUP_SIZE)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let size = textureDimensions(ao_in);
    if gid.x >= size.x || gid.y >= size.y {
        return;
    }
    let a = textureLoad(ao_in, vec2<i32>(gid.xy), 0).x;
    textureStore(out_tex, vec2<i32>(gid.xy), vec4<f32>(a, a, a, 1.0));
}

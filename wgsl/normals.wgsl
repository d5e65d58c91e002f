// Normals from depth alone (ao_from_gbuffer without normals): each texel's view
// normal from its neighbours' view positions, taking on each axis the neighbour
// whose view z differs less from the texel's (the one on the same surface at a
// silhouette, so the normal does not smear across the depth edge).  A texel with no
// neighbour on an axis (image edge or background on both sides) faces the camera.
// Writes (normal, the G-buffer's depth) into a copy that replaces the G-buffer.
// Runs at full resolution after linearize_depth.wgsl.
// Twin: hbao_wgpu/validation/twin/depth.py, derive_normals().
#include "common.wgsl"

#include "bindings.wgsl"

fn pos_at(q: vec2<i32>, z: f32) -> vec3<f32> {
    let ndc = pixel_to_ndc(P, vec2<f32>(q) + 0.5);
    return view_pos(P, ndc.x, ndc.y, z);
}

// The view z of texel q, 0 outside the image (as background).
fn z_at(q: vec2<i32>) -> f32 {
    if q.x < 0 || q.y < 0 || f32(q.x) >= P.width || f32(q.y) >= P.height {
        return 0.0;
    }
    return load_r32(z_full, q);
}

// The difference along one axis (step o): to the neighbour ahead (+o) or from the
// one behind (-o), whichever has the smaller |dz|; ahead on a tie.  w = 0: neither.
fn axis_diff(px: vec2<i32>, o: vec2<i32>, c: vec3<f32>, zc: f32) -> vec4<f32> {
    let za = z_at(px + o);
    let zb = z_at(px - o);
    let has_a = za != 0.0;
    let has_b = zb != 0.0;
    if has_a && (!has_b || abs(za - zc) <= abs(zb - zc)) {
        return vec4<f32>(pos_at(px + o, za) - c, 1.0);
    }
    if has_b {
        return vec4<f32>(c - pos_at(px - o, zb), 1.0);
    }
    return vec4<f32>(0.0);
}

@compute @workgroup_size(WORKGROUP_SIZE, WORKGROUP_SIZE)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let px = vec2<i32>(gid.xy);
    let inside = f32(px.x) < P.width && f32(px.y) < P.height;
    if !inside {
        return;
    }
    let zc = load_r32(z_full, px);
    let g = textureLoad(gbuf, px, 0);
    if zc == 0.0 {
        textureStore(g_out, px, vec4<f32>(0.0, 0.0, 0.0, 1.0));  // background: the clear value
        return;
    }
    let c = pos_at(px, zc);
    var ray = c;
    if ORTHO {
        ray = vec3<f32>(0.0, 0.0, -1.0);
    }
    let dx = axis_diff(px, vec2<i32>(1, 0), c, zc);
    let dy = axis_diff(px, vec2<i32>(0, 1), c, zc);
    var n = -normalize(ray);
    let m = cross(dy.xyz, dx.xyz);
    let len2 = dot(m, m);
    if dx.w > 0.0 && dy.w > 0.0 && len2 > 0.0 {
        n = m * inverseSqrt(len2);
    }
    if dot(n, ray) > 0.0 {
        n = -n;  // face the camera, as the G-buffer pass does
    }
    textureStore(g_out, px, vec4<f32>(n, g.w));
}

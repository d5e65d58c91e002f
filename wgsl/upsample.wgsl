// Depth- and normal-aware upsampling of AO from a lower resolution to the full
// one.  A full-resolution pixel takes the AO texels whose source texels are the
// four nearest (the corners of its block), weighted bilinearly by distance, by
// how close the source point lies to the pixel's tangent plane (a Gaussian in
// plane distance with width UPSAMPLE_PLANE * R), and by normal agreement
// (max(n_p . n_q, 0)^8), so AO from across a depth edge or a crease does not
// bleed in.  Where every weight vanishes (a pixel no source texel shares a
// surface with) it takes the texel nearest its plane.
// Twin: hbao_wgpu/validation/twin.py, upsample().
#include "common.wgsl"

const UPSAMPLE_PLANE: f32 = 0.05;  // plane-distance width, in AO radii

@group(1) @binding(0) var gbuf: texture_2d<f32>;      // full resolution: normals
@group(1) @binding(1) var z_full: texture_2d<f32>;    // full resolution: view z
@group(1) @binding(2) var ao_low: texture_2d<f32>;    // AO at the lower resolution
@group(1) @binding(3) var ao_out: texture_storage_2d<r32float, write>;

// View position of full-resolution texel q (size: the full image).
fn full_pos(q: vec2<i32>, z: f32, size: vec2<f32>) -> vec3<f32> {
    let c = vec2<f32>(q) + 0.5;
    let ndc = vec2<f32>(c.x / size.x * 2.0 - 1.0, 1.0 - c.y / size.y * 2.0);
    return view_pos(P, ndc.x, ndc.y, z);
}

@compute @workgroup_size(WORKGROUP_SIZE, WORKGROUP_SIZE)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let size_u = textureDimensions(z_full);
    if gid.x >= size_u.x || gid.y >= size_u.y {
        return;
    }
    let px = vec2<i32>(gid.xy);
    let zp = textureLoad(z_full, px, 0).x;
    if zp == 0.0 {
        textureStore(ao_out, px, vec4<f32>(1.0));
        return;
    }
    let size = vec2<f32>(size_u);
    let low = vec2<i32>(textureDimensions(ao_low));
    let f = i32(RES_FACTOR);
    let pp = full_pos(px, zp, size);
    let np = textureLoad(gbuf, px, 0).xyz;
    let i0 = px / f;
    let frac = vec2<f32>(px - i0 * f) / f32(f);
    let inv_width = 1.0 / (UPSAMPLE_PLANE * P.radius);
    var sum = 0.0;
    var wsum = 0.0;
    var best_d = 3.0e38;
    var best_ao = 1.0;
    for (var k = 0; k < 4; k++) {
        let o = vec2<i32>(k & 1, k >> 1u);
        let q = min(i0 + o, low - 1);
        let src = q * f;
        let zq = textureLoad(z_full, src, 0).x;
        if zq == 0.0 {
            continue;  // a background texel has no AO to give
        }
        let aq = textureLoad(ao_low, q, 0).x;
        let dplane = abs(dot(np, full_pos(src, zq, size) - pp));
        if dplane < best_d {
            best_d = dplane;
            best_ao = aq;
        }
        let bx = select(1.0 - frac.x, frac.x, o.x == 1);
        let by = select(1.0 - frac.y, frac.y, o.y == 1);
        let t = dplane * inv_width;
        let nq = textureLoad(gbuf, src, 0).xyz;
        let c = max(dot(np, nq), 0.0);
        let c2 = c * c;
        let c4 = c2 * c2;
        let w = bx * by * exp(-t * t) * c4 * c4;
        sum += w * aq;
        wsum += w;
    }
    var ao = best_ao;
    if wsum > 1e-6 {
        ao = sum / wsum;
    }
    textureStore(ao_out, px, vec4<f32>(ao));
}

// Depth- and normal-aware upsampling of AO from a lower resolution to the full
// one.  A full-resolution pixel takes the AO texels whose source texels are the
// four nearest (the corners of its block), weighted bilinearly by distance, by
// how close the source point lies to the pixel's tangent plane (a Gaussian in
// plane distance with width UPSAMPLE_PLANE * R), and by normal agreement
// (max(n_p . n_q, 0)^8), so AO from across a depth edge or a crease does not
// bleed in.  Where every weight vanishes (a pixel no source texel shares a
// surface with) it takes the texel nearest its plane.
//
// Every pixel of one RES_FACTOR x RES_FACTOR block has the same four corners, so
// one invocation per AO texel (block) loads the corners once (the source texels'
// view z, normal and AO; group 0 binds no AO-resolution view z) and
// then weighs them for each pixel of its block: per pixel only its own view z and
// normal are read.
//
// Flat blocks: where all four corners are surface and their AO lies within
// UPSAMPLE_FLAT of each other, any convex combination of them is within
// UPSAMPLE_FLAT of the weighted one (which is a convex combination too), so those
// pixels take the plain bilinear blend and skip their normal, position and
// weights (about two thirds of the surface blocks of the demo scene).  Guarded by
// tests/gpu/test_resolution.py::test_flat_blocks_are_within_the_bound_of_the_weighted_upsample.
// Twin: hbao_wgpu/validation/twin/blur_pass.py, upsample().
#include "common.wgsl"
#include "tile_list.wgsl"

const UPSAMPLE_PLANE: f32 = 0.05;  // plane-distance width, in AO radii
const UPSAMPLE_FLAT: f32 = 1.0 / 255.0;  // AO spread of a flat block: one step of an 8-bit image

// gbuf, z_full (full resolution), ao_low, ao_out and tiles (TILED: the blocks of the
// tiles wgsl/tiles_upsample.wgsl lists, tile_list.wgsl)
#include "bindings.wgsl"

// View position of full-resolution texel q (size: the full image).
fn full_pos(q: vec2<i32>, z: f32, size: vec2<f32>) -> vec3<f32> {
    let c = vec2<f32>(q) + 0.5;
    let ndc = vec2<f32>(c.x / size.x * 2.0 - 1.0, 1.0 - c.y / size.y * 2.0);
    return view_pos(P, ndc.x, ndc.y, z);
}

// One corner of a block: a source texel with its AO (z = 0: background, no AO to give).
struct Corner {
    pos: vec3<f32>,
    n: vec3<f32>,
    ao: f32,
    z: f32,
};

fn corner(i0: vec2<i32>, o: vec2<i32>, low: vec2<i32>, size: vec2<f32>) -> Corner {
    let q = min(i0 + o, low - 1);
    let src = q * i32(RES_FACTOR);
    var c: Corner;
    c.z = load_r32(z_full, src);  // the downsample's one fixed texel: the AO-resolution view z at q
    if c.z != 0.0 {
        c.pos = full_pos(src, c.z, size);
        c.n = load_rgba32(gbuf, src).xyz;
        c.ao = load_r32(ao_low, q);
    }
    return c;
}

// Bilinear weight of corner o = (k & 1, k >> 1) at the fraction frac of its block.
fn bilinear(o: vec2<i32>, frac: vec2<f32>) -> f32 {
    let bx = select(1.0 - frac.x, frac.x, o.x == 1);
    let by = select(1.0 - frac.y, frac.y, o.y == 1);
    return bx * by;
}

// The upsampled AO of pixel px (view z zp != 0) from its block's corners.
fn upsample_pixel(px: vec2<i32>, zp: f32, frac: vec2<f32>, corners: array<Corner, 4>, size: vec2<f32>) -> f32 {
    let pp = full_pos(px, zp, size);
    let np = load_rgba32(gbuf, px).xyz;
    let inv_width = 1.0 / (UPSAMPLE_PLANE * P.radius);
    var sum = 0.0;
    var wsum = 0.0;
    var best_d = 3.0e38;
    var best_ao = 1.0;
    for (var k = 0; k < 4; k++) {
        let o = vec2<i32>(k & 1, k >> 1u);
        let c = corners[k];
        if c.z == 0.0 {
            continue;  // a background texel has no AO to give
        }
        let dplane = abs(dot(np, c.pos - pp));
        if dplane < best_d {
            best_d = dplane;
            best_ao = c.ao;
        }
        let t = dplane * inv_width;
        let a = max(dot(np, c.n), 0.0);
        let a2 = a * a;
        let a4 = a2 * a2;
        let w = bilinear(o, frac) * exp(-t * t) * a4 * a4;
        sum += w * c.ao;
        wsum += w;
    }
    if wsum > 1e-6 {
        return sum / wsum;
    }
    return best_ao;
}

@compute @workgroup_size(WORKGROUP_SIZE, WORKGROUP_SIZE)
fn main(
    @builtin(global_invocation_id) gid: vec3<u32>,
    @builtin(workgroup_id) wg: vec3<u32>,
    @builtin(local_invocation_id) local: vec3<u32>,
) {
    let low = vec2<i32>(textureDimensions(ao_low));
    var i0 = vec2<i32>(gid.xy);
    if TILED {
        let unit = listed_unit(tiles.header, wg);
        i0 = vec2<i32>(i32(OFF_LIST));  // past the list's end: off the image
        if unit < tiles.header.w {
            i0 = vec2<i32>(tile_texel(tiles.list[unit], local));
        }
    }
    if i0.x >= low.x || i0.y >= low.y {
        return;
    }
    let size_i = vec2<i32>(textureDimensions(z_full));
    let size = vec2<f32>(size_i);
    let corners = array<Corner, 4>(
        corner(i0, vec2<i32>(0, 0), low, size),
        corner(i0, vec2<i32>(1, 0), low, size),
        corner(i0, vec2<i32>(0, 1), low, size),
        corner(i0, vec2<i32>(1, 1), low, size),
    );
    var lo = 1.0e30;
    var hi = -1.0e30;
    var surface = true;
    for (var k = 0; k < 4; k++) {
        surface = surface && corners[k].z != 0.0;
        lo = min(lo, corners[k].ao);
        hi = max(hi, corners[k].ao);
    }
    let flat = surface && hi - lo <= UPSAMPLE_FLAT;
    let f = i32(RES_FACTOR);
    for (var j = 0; j < f * f; j++) {
        let px = i0 * f + vec2<i32>(j % f, j / f);
        if px.x >= size_i.x || px.y >= size_i.y {
            continue;  // the last block row or column past the image's edge
        }
        let zp = load_r32(z_full, px);
        let frac = vec2<f32>(px - i0 * f) / f32(f);
        var ao = 1.0;
        if zp != 0.0 && flat {
            ao = 0.0;
            for (var k = 0; k < 4; k++) {
                ao += bilinear(vec2<i32>(k & 1, k >> 1u), frac) * corners[k].ao;
            }
        } else if zp != 0.0 {
            ao = upsample_pixel(px, zp, frac, corners, size);
        }
        textureStore(ao_out, px, vec4<f32>(ao));
    }
}

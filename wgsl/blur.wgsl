// Separable blur, one axis per dispatch, BLUR_BLOCK texels per invocation: each
// invocation blurs a run of BLUR_BLOCK consecutive texels along the axis and loads
// every texel of their joint window (BLUR_BLOCK + 2 RADIUS texels) once, so a texel
// is loaded (BLUR_BLOCK + 2 RADIUS) / BLUR_BLOCK times per pass instead of
// 2 RADIUS + 1 times.  Weights from Python (params.blur_plan): K(r), and with
// BILATERAL a cross-bilateral blur whose weights also fall with the view-depth
// difference to the centre: w = K(r) * exp(-(dz * sharpness)^2), sharpness already
// divided by the AO radius.  Background texels are left at 1 and never enter a
// surface's average; taps outside the image are dropped and the weights
// renormalised.  The BLUR_BLOCK outputs are the lanes of vec4 sums (BLUR_BLOCK = 4).
// Twin: hbao_wgpu/validation/twin/blur_pass.py, blur_axis() (tests/gpu/test_blur.py::
// test_blur_passes_match_twin and test_blocked_blur_matches_the_twin_at_block_edges).
#include "common.wgsl"
#include "tile_list.wgsl"

override AXIS: u32 = 0u;          // 0: along x, 1: along y
override RADIUS: i32 = 2;         // half-width; at most 63 - BLUR_BLOCK + 1 (the kernel's 64 slots)
override BILATERAL: bool = false; // depth-aware weights

struct Kernel {
    w: array<vec4<f32>, 16>,  // w[i / 4][i % 4] = weight of offset +-i; 0 beyond RADIUS
};

// K, src, dst and tiles (TILED: the tiles of the blur list (wgsl/tiles.wgsl), BLUR_TILES_PER_GROUP per workgroup)
#include "bindings.wgsl"

// The invocation (run of BLUR_BLOCK texels along AXIS) that invocation `li` of workgroup
// `wg` runs over the list: tile (its unit, tile_list.wgsl) * BLUR_TILES_PER_GROUP + li /
// a tile's invocations; (-1, -1) past the list's end (header.w: the tiles listed).
fn listed_invocation(wg: vec3<u32>, li: u32) -> vec2<i32> {
    let per_tile = TILE * TILE / u32(BLUR_BLOCK);  // invocations per tile
    let k = listed_unit(tiles.header, wg) * BLUR_TILES_PER_GROUP + li / per_tile;
    if k >= tiles.header.w {
        return vec2<i32>(-1);
    }
    let code = tiles.list[k];
    let tile = vec2<u32>(code & 0xffffu, code >> 16u);
    let j = li % per_tile;
    let runs = TILE / u32(BLUR_BLOCK);  // runs across a tile's side along the axis
    if AXIS == 0u {
        return vec2<i32>(tile * vec2<u32>(runs, TILE) + vec2<u32>(j % runs, j / runs));
    }
    return vec2<i32>(tile * vec2<u32>(TILE, runs) + vec2<u32>(j % TILE, j / TILE));
}

// K(|i|), 0 for |i| > RADIUS (the kernel buffer is zero there).
fn k(i: i32) -> f32 {
    let a = abs(i);
    return K.w[a / 4][a % 4];
}

@compute @workgroup_size(WORKGROUP_SIZE, WORKGROUP_SIZE)
fn main(
    @builtin(global_invocation_id) gid: vec3<u32>,
    @builtin(workgroup_id) wg: vec3<u32>,
    @builtin(local_invocation_index) li: u32,
) {
    let size = vec2<i32>(textureDimensions(src));
    let step = select(vec2<i32>(0, 1), vec2<i32>(1, 0), AXIS == 0u);
    var run = vec2<i32>(gid.xy);
    if TILED {
        run = listed_invocation(wg, li);
    }
    // the run's first texel: invocations step BLUR_BLOCK texels along the axis
    let p0 = select(run * vec2<i32>(1, BLUR_BLOCK), run * vec2<i32>(BLUR_BLOCK, 1), AXIS == 0u);
    if p0.x < 0 || p0.x >= size.x || p0.y >= size.y {
        return;
    }
    let n = min(BLUR_BLOCK, dot(size - p0, step));  // outputs inside the image
    var zc = vec4<f32>(0.0);  // lane b: view z of output b (0: background or outside)
    for (var b = 0; b < n; b++) {
        zc[b] = load_r32(zbuf, p0 + step * b);
    }
    if all(zc == vec4<f32>(0.0)) {
        for (var b = 0; b < n; b++) {
            textureStore(dst, p0 + step * b, vec4<f32>(1.0));
        }
        return;
    }
    var sum = vec4<f32>(0.0);
    var wsum = vec4<f32>(0.0);
    let lanes = vec4<i32>(0, 1, 2, 3);
    for (var j = -RADIUS; j < BLUR_BLOCK + RADIUS; j++) {
        let q = p0 + step * j;
        if any(q < vec2<i32>(0)) || any(q >= size) {
            continue;
        }
        let zq = load_r32(zbuf, q);
        if zq == 0.0 {
            continue;
        }
        // tap j is offset j - b from output b
        let d = j - lanes;
        var w = vec4<f32>(k(d.x), k(d.y), k(d.z), k(d.w));
        if BILATERAL {
            let dz = (zq - zc) * P.sharpness;
            w *= exp(-dz * dz);
        }
        sum += w * load_r32(src, q);
        wsum += w;
    }
    let ao = sum / wsum;
    for (var b = 0; b < n; b++) {
        textureStore(dst, p0 + step * b, vec4<f32>(select(1.0, ao[b], zc[b] != 0.0)));
    }
}

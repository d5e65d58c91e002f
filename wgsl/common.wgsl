// Shared by the compute passes: the constants block, the bindings every compute
// pass has at the same place, and position reconstruction from view z.
#include "params.wgsl"
#include "depth.wgsl"
#include "reads.wgsl"

// Group 0 is the same in every compute pass (hbao_wgpu/gpu/passes/base.py,
// SHARED_BINDINGS): the constants P and the view-z texture zbuf written by the
// depth-linearisation pass (0 = background), read with load_r32 (reads.wgsl).
// Each pass's own resources are in group 1 (its `#include "bindings.wgsl"`).
#include "shared_bindings.wgsl"

// View-space position of the point at NDC (s, t) with view z: on the ray from the
// eye (perspective) or on the ray parallel to -z (ORTHO).  The shifts are 0 for a
// centred camera and add exactly nothing.
fn view_pos(p: Params, s: f32, t: f32, z: f32) -> vec3<f32> {
    var scale = -z;
    if ORTHO {
        scale = 1.0;
    }
    return vec3<f32>((s + p.shift_x) * p.inv_p00 * scale, (t + p.shift_y) * p.inv_p11 * scale, z);
}

// At a lower AO resolution (Settings.resolution, factor RES_FACTOR) AO texel i is
// full-resolution texel RES_FACTOR * i, whose centre lies p.texel_shift AO texels
// from the AO texel's centre; p.width and p.height are then the full size /
// RES_FACTOR.  At full resolution the shift is 0 and nothing changes (the golden
// test, tests/gpu/test_golden.py, holds the full-resolution output bit for bit).
override RES_FACTOR: u32 = 1u;

// NDC of a point given in AO-texel coordinates (x right, y down, texel centres at +0.5).
fn pixel_to_ndc(p: Params, q: vec2<f32>) -> vec2<f32> {
    return vec2<f32>((q.x + p.texel_shift) / p.width * 2.0 - 1.0, 1.0 - (q.y + p.texel_shift) / p.height * 2.0);
}

// A G-buffer texel is background when its normal is zero (the clear value); the
// twin's is_background is the same test.
fn is_background(g: vec4<f32>) -> bool {
    return dot(g.xyz, g.xyz) < 0.25;
}

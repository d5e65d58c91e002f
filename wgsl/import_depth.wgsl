// Renderer.encode_ao's first pass (hbao_wgpu/gpu/external.py): the view z of every
// texel of the caller's depth texture into the view-z texture, and the G-buffer
// normals, so the passes after it run as they do on an uploaded G-buffer.  It takes
// the place of linearize_depth.wgsl.
//   DEPTH_KIND 0: a WebGPU depth buffer, d = clip z / clip w in [0, 1] of the
//     projection it was drawn with (forward or reversed Z).  With e = d - far_d exact
//     (far_d = 0 or 1, the depth of the far plane: Sterbenz), perspective
//     z = -k1 / (e + k0), k0 = a + far_d, k1 = b (the matrix's z row a, b): the two
//     terms have the same sign, so no cancellation near the far end of a forward
//     depth buffer; orthographic z = (e + k0) / k1.  Background: d at or beyond far_d, or
//     not finite.
//   DEPTH_KIND 1: linear view distance -z; background where it is not finite and > 0.
// HAS_NORMALS: the caller's view-space normals; a zero (or non-finite) one marks
// background, one already unit to 1e-6 is used as given, any other is normalised,
// and one facing away from the camera is flipped (hbao_wgpu/gbuffer.py's rules).
// g_out is a scratch texture the pass copies over the G-buffer when normals are
// given (hbao_wgpu/gpu/passes/, ImportDepthPass); without, the normals pass writes
// every G-buffer texel and g_out (a placeholder (0, 0, 1)) goes unused.
// LAYER2: the second depth layer (Settings.layers = 2) into layer 2's view z; binding 1
// is then layer 1's view z (written by the dispatch before), and a texel where layer 1
// is background or that lies less than D.min_separation behind layer 1 is dropped
// (nothing behind): the depth peel's rule (gbuffer_peel.wgsl), enforced here because
// the caller's texture cannot be checked on the CPU.  g_out goes unused.
// Guarded by tests/gpu/test_texture_api.py.
#include "common.wgsl"

struct Decode {
    k0: f32,
    k1: f32,
    far_d: f32,
    sign: f32,  // +1: forward Z (background d >= far_d = 1), -1: reversed (d <= far_d = 0)
    min_separation: f32,  // LAYER2: params.layer_separation, view units
};

override DEPTH_KIND: u32 = 0u;
override HAS_NORMALS: bool = false;
override LAYER2: bool = false;
const UNIT_TOL: f32 = 1e-6;  // gbuffer.py UNIT_TOL
const FLIP_TOL: f32 = 1e-6;  // gbuffer.py FLIP_TOL

#include "bindings.wgsl"

// Whether x is neither NaN nor infinite, by its exponent bits: a comparison (x == x,
// x <= F32_MAX) is what a compiler's fast math may fold away.
fn finite(x: f32) -> bool {
    return (bitcast<u32>(x) & 0x7f800000u) != 0x7f800000u;
}

// View z of a stored depth; 0 for background.
fn view_z_of(d: f32) -> f32 {
    if !finite(d) {
        return 0.0;
    }
    if DEPTH_KIND == 1u {
        if d > 0.0 {
            return -d;
        }
        return 0.0;
    }
    let e = d - D.far_d;
    if !(D.sign * e < 0.0) {
        return 0.0;
    }
    if ORTHO {
        return (e + D.k0) / D.k1;
    }
    return -D.k1 / (e + D.k0);
}

@compute @workgroup_size(WORKGROUP_SIZE, WORKGROUP_SIZE)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let px = vec2<i32>(gid.xy);
    if f32(px.x) >= P.width || f32(px.y) >= P.height {
        return;
    }
    var z = view_z_of(textureLoad(depth_in, px, 0).x);
    if LAYER2 {
        let z1 = textureLoad(normals_in, px, 0).x;
        if z1 == 0.0 || z > z1 - D.min_separation {
            z = 0.0;
        }
        textureStore(z_out, px, vec4<f32>(z));
        return;
    }
    var g = vec4<f32>(0.0, 0.0, 0.0, 1.0);  // background: the G-buffer's clear value
    if z != 0.0 {
        g = vec4<f32>(0.0, 0.0, 1.0, 0.0);
        if HAS_NORMALS {
            let n = textureLoad(normals_in, px, 0).xyz;
            let len2 = dot(n, n);
            if len2 > 0.0 && finite(len2) {
                var u = n;
                if abs(len2 - 1.0) > UNIT_TOL {
                    u = n * inverseSqrt(len2);
                }
                let ndc = pixel_to_ndc(P, vec2<f32>(px) + 0.5);
                var ray = normalize(view_pos(P, ndc.x, ndc.y, z));
                if ORTHO {
                    ray = vec3<f32>(0.0, 0.0, -1.0);
                }
                if dot(u, ray) > FLIP_TOL {
                    u = -u;
                }
                g = vec4<f32>(u, 0.0);
            } else {
                z = 0.0;
                g = vec4<f32>(0.0, 0.0, 0.0, 1.0);
            }
        }
    }
    textureStore(z_out, px, vec4<f32>(z));
    textureStore(g_out, px, g);
}

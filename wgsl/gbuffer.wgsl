// G-buffer render pass: view-space face normal (rgb) and encoded depth (a) in
// one rgba32float texel (location 0), and the view z of that stored depth in an
// r32float target (location 1), the texture every later pass reads: so a mesh
// render needs no depth-linearisation pass.  Background keeps the clear values
// (0, 0, 0, 1) and view z 0 (valid z is <= -near < 0).
#include "depth.wgsl"

struct Camera {
    view: mat4x4<f32>,     // world (relative to the mesh's origin) -> view
    proj_zo: mat4x4<f32>,  // rasterizer projection, reversed Z: clip z in [0, w], near -> w, far -> 0
    proj_gl: mat4x4<f32>,  // OpenGL projection, clip z in [-w, w]: defines the 'ogl' depth
};

#include "bindings.wgsl"

struct VertexOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) pos_view: vec3<f32>,
};

@vertex
fn vs_main(@location(0) pos_world: vec3<f32>) -> VertexOut {
    let pv = cam.view * vec4<f32>(pos_world, 1.0);
    var out: VertexOut;
    out.clip = cam.proj_zo * pv;
    out.pos_view = pv.xyz;
    return out;
}

// The direction of the view ray through a view point: from the eye, or -z in an
// orthographic view (hbao_wgpu/gbuffer.py's _facing_camera is the same rule).
fn view_ray(pos_view: vec3<f32>) -> vec3<f32> {
    if ORTHO {
        return vec3<f32>(0.0, 0.0, -1.0);
    }
    return pos_view;
}

// The G-buffer texel of a fragment: what both the first layer (fs_main) and the
// peeled second layer (fs_peel) store, so the two layers share one encoding.
fn gbuffer_texel(in: VertexOut) -> vec4<f32> {
    // Face normal from screen-space derivatives of the view position.
    let dx = dpdx(in.pos_view);
    let dy = dpdy(in.pos_view);
    let c = cross(dx, dy);
    let len2 = dot(c, c);
    var n: vec3<f32>;
    if len2 > 1e-30 && len2 < 1e30 {
        n = c * inverseSqrt(len2);
    } else {
        // |c|^2 would underflow or overflow float32 (a scene of size 1e-9 or 1e12, all
        // within the accepted radius range): the same direction from derivatives each
        // scaled to unit size first.  Scale invariance is guarded by
        // tests/gpu/test_hard_cases.py::test_ao_is_scale_invariant_over_the_whole_range.
        let a = dx / max(max(abs(dx.x), abs(dx.y)), max(abs(dx.z), 1e-37));
        let b = dy / max(max(abs(dy.x), abs(dy.y)), max(abs(dy.z), 1e-37));
        let cs = cross(a, b);
        let l2 = dot(cs, cs);
        if l2 > 0.0 {
            n = cs * inverseSqrt(l2);
        } else {
            // a sub-pixel sliver: its derivatives are parallel; face the camera
            n = -normalize(view_ray(in.pos_view));
        }
    }
    // Face the camera whatever the winding.
    if dot(n, view_ray(in.pos_view)) > 0.0 {
        n = -n;
    }
    let d = encode_depth(in.pos_view, cam.proj_gl * vec4<f32>(in.pos_view, 1.0));
    return vec4<f32>(n, d);
}

// What the fragment shaders write: the G-buffer texel and its view z.
struct GBufferOut {
    @location(0) texel: vec4<f32>,
    @location(1) view_z: f32,
};

// The view z is decoded from the stored depth with the same decode_view_z as the
// depth-linearisation pass (which an own G-buffer still goes through), not taken
// from pos_view.z: both paths then give the same view z for the same G-buffer, to
// the bit (tests/gpu/test_render_calls.py::test_gbuffer_pass_writes_the_view_z_of_its_
// stored_depth, test_ao_from_own_gbuffer_matches_render).  proj_gl's (3, 3) and (3, 4) entries are Params.p22, p23.
fn gbuffer_out(in: VertexOut) -> GBufferOut {
    let g = gbuffer_texel(in);
    return GBufferOut(g, decode_view_z(g.w, cam.proj_gl[2][2], cam.proj_gl[3][2]));
}

@fragment
fn fs_main(in: VertexOut) -> GBufferOut {
    return gbuffer_out(in);
}

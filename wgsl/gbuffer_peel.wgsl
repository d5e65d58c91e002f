// The G-buffer pass of the second depth layer: wgsl/gbuffer.wgsl with vs_peel and
// fs_peel (the layer-2 G-buffer texel and its view z, as fs_main writes layer 1's).
#include "gbuffer.wgsl"

// Layer 2 (Settings.layers = 2): depth peeling with a minimum separation (Mara,
// McGuire, Nowrouzezahrai and Luebke, "Fast Global Illumination Approximations on
// Deep G-Buffers", HPG 2016).  A fragment survives only where layer 1 has a surface
// and the fragment lies at least peel.min_separation behind it; the z-test then
// keeps the nearest survivor.  Pixels where nothing survives keep the background
// clear value.  Twin check: hbao_wgpu/validation/twin/gbuffer.py peel_violations, guarded by
// tests/gpu/test_layers.py::test_layer_two_is_background_or_behind_layer_one.
struct Peel {
    min_separation: f32,  // view units (params.layer_separation)
};

// This pass renders at the AO resolution (PeelPass: below full resolution cam.proj_zo is
// moved so that texel i samples the centre of full-resolution texel RES_FACTOR * i), and
// layer1_z is layer 1's view z there (the downsample's texel RES_FACTOR * i): the fragment
// and the layer-1 z it is compared with belong to one pixel.  Its bindings (cam,
// layer1_z, peel) come with gbuffer.wgsl's `#include "bindings.wgsl"`.

// Facing: the back face of a closed, consistently wound object (the far side of the
// volume whose front layer 1 may show) gets its view z negated (> 0) and its normal
// facing AWAY from the camera; every other fragment is stored as in layer 1.  The
// per-vertex `orient` (hbao_wgpu/facing.py: +1 wound outward, -1 inward, 0 open or
// inconsistent) says where the rasteriser's front_facing means that; with 0 the
// fragment counts as a front face.  The twin reads the facing back from the normal
// (twin.linearize_depth, layer 2).  Guarded by tests/gpu/test_layers.py, the facing tests.
struct PeelOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) pos_view: vec3<f32>,
    // equal on a triangle's three vertices (facing.py), so any provoking vertex gives the triangle's
    @location(1) @interpolate(flat, either) orient: f32,
};

@vertex
fn vs_peel(@location(0) pos_world: vec3<f32>, @location(1) orient: f32) -> PeelOut {
    let pv = cam.view * vec4<f32>(pos_world, 1.0);
    return PeelOut(cam.proj_zo * pv, pv.xyz, orient);
}

// Ties: where a back face and a front face coincide (an object resting on the floor:
// its bottom lies in the floor's top), the back face wins: it closes the object's
// volume, and the front face behind it would make the object a thin slab with a gap.
// Its depth is moved nearer by 2^-20 of itself (reversed Z: larger is nearer), far more
// than the rounding that decides such ties and far less than any real gap; without it
// the winner flipped with the scene's scale
// (tests/gpu/test_hard_cases.py::test_two_layers_are_scale_invariant_at_the_ends_of_the_range).
struct PeelFragOut {
    @location(0) texel: vec4<f32>,
    @location(1) view_z: f32,
    @builtin(frag_depth) depth: f32,
};

@fragment
fn fs_peel(in: PeelOut, @builtin(front_facing) front: bool) -> PeelFragOut {
    // before any discard: its screen-space derivatives need every fragment of the quad
    let out = gbuffer_out(VertexOut(in.clip, in.pos_view));
    let z1 = textureLoad(layer1_z, vec2<i32>(floor(in.clip.xy)), 0).x;
    if z1 == 0.0 || in.pos_view.z > z1 - peel.min_separation {
        discard;  // nothing in front here, or closer than the separation behind layer 1
    }
    // the depth from the view-space point, not the rasteriser's window z: a backend that
    // maps WebGPU's [0, 1] depth through OpenGL's [-1, 1] rounds the window z too coarsely
    // for the tie rule's 2^-20
    let c = cam.proj_zo * vec4<f32>(in.pos_view, 1.0);
    let depth = clamp(c.z / c.w, 0.0, 1.0);
    if (in.orient > 0.5 && !front) || (in.orient < -0.5 && front) {  // a back face
        return PeelFragOut(vec4<f32>(-out.texel.xyz, out.texel.w), -out.view_z, min(depth * (1.0 + 0x1p-20f), 1.0));
    }
    return PeelFragOut(out.texel, out.view_z, depth);
}

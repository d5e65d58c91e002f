// HBAO compute pass.  One invocation per pixel: march DIRECTIONS screen-space
// directions (groups of 4 orthogonal ones, as pairs of opposite directions =
// slices) for up to STEPS samples each, and integrate the horizon either the
// original HBAO way (uniform, solid angle; Bavoil et al. 2008) or the GTAO way
// (cosine-weighted; Jimenez et al. 2016).  Switched-off effects are `override`
// constants, so the compiler removes their code.
// Twin: hbao_wgpu/validation/twin/hbao_pass.py hbao(), and the functions named as here in hbao_wgpu/validation/twin/.
#include "march.wgsl"
#include "depth_mips_read.wgsl"

override SNAP: bool = true;        // snap samples to texel centres
override ATTENUATION: bool = true; // W(r) = 1 - r^2 / R^2
override ESTIMATOR: u32 = 0u;      // 0: HBAO (uniform), 1: GTAO (cosine)
override LAYERS: u32 = 1u;         // depth layers marched (Settings.layers)
override LAYER2_EMPTY: bool = false; // LAYERS = 2 as if layer 2 held nothing (the layers='auto' probe)
override THIN: f32 = 0.2;           // LAYERS = 2: params.THIN_LAYER, at most Settings.layer_separation
override LONE: f32 = 0.3;           // LAYERS = 2: params.LONE_LAYER, at most Settings.layer_separation
override DEEP: f32 = 0.5;           // LAYERS = 2: params.UNKNOWN_DEPTH
override STEP_DEEP: f32 = 4.0;      // LAYERS = 2: params.STEP_LAYER, layer 1's least depth in march steps
override PAIR_LOADS: bool = true;   // march_horizon's stepping loop loads two samples at a time

// gbuf, noise_tex, ao_out, zpair, zmips and tiles.  zpair (LAYERS = 2): both layers' view z in one texel (x: layer 1, y: layer 2; 0 = nothing
// behind), wgsl/layer_pair.wgsl; never read with one layer (then bound to a 1x1 stand-in)
#include "bindings.wgsl"

// The march reads both view z with one load from zpair, except where layer 2 is taken
// as empty (the probe's LAYER2_EMPTY run, bound to layer 1 alone) and with DEPTH_MIPS
// (layer 1 from the level's texel of the chain, layer 2 from zpair at that texel).

// Two layers (LAYERS = 2).  Each sample texel offers the visible point (layer 1) and
// the nearest point at least layer_separation behind it (layer 2, depth-peeled:
// wgsl/gbuffer_peel.wgsl), with its facing in the sign of layer 2's view z (> 0: the back face of
// a closed, consistently wound object, hbao_wgpu/facing.py).  HBAO marches sectors
// (march_sectors): the occluders under a texel are segments of its view ray, so a thin
// object in front no longer hides everything behind it:
//   layer 1's object from z1 to its back face z2 where layer 2 is one; else, before a
//   front face, 0.2 R thick (params.THIN_LAYER), with nothing behind 0.3 R
//   (params.LONE_LAYER), each at most layer_separation: a closed object thicker than
//   that would have its back face in layer 2; and at least 4 march steps deep
//   (params.STEP_LAYER), what a sparse march's sample stands for;
//   layer 2's object (a front face) R / 2 deep (params.UNKNOWN_DEPTH).
// Each covers the bins of sin h between its ends' elevations, over its part above the
// pixel's face plane only (hbao_sectors.wgsl above_plane); a bin first covered by a
// sample (the samples march outward) adds W(r) of that sample's nearest point.
// What it estimates: HBAO's uniform AO with the falloff W over the union of those
// segments.  Where it still differs from ray-traced truth: (1) unknown depths are
// guesses: too deep darkens what lies behind an object (the city's streets behind a
// house), too shallow opens gaps; (2) surfaces less than layer_separation behind layer
// 1 and third layers are never seen; (3) 32 bins quantise each direction's occlusion
// to 1/32 of its span, and a segment's W is that of its nearest point, not of each
// bin's own hit; (4) off-screen occluders are missing as with one layer.  GTAO marches
// the same segments (hbao_gtao.wgsl gtao_sectors), its bins uniform in each slice
// side's cosine-weighted arc, at an acos per segment end: a horizon would count
// everything below it as occluded and close the gap under an overhang.
// Twin: hbao_wgpu/validation/twin/, the same names, layer 2 in march.py _steps.

const K0_MIN: f32 = 1e-6;  // main: the least |n . ray| of a pixel's own ray (plane_dir)

// What every march of one pixel shares, computed once per pixel.
struct Pixel {
    pos: vec3<f32>,      // view position of the pixel's point
    nrm: vec3<f32>,      // its unit normal, facing the camera
    npos: f32,           // dot(nrm, pos): the face plane's offset
    ray: vec3<f32>,      // texel_ray of the pixel's own texel: pos = point_on(ray, z)
    nk: vec3<f32>,       // nrm / dot(nrm, ray) (perspective: plane_dir), so dot(nk, ray) = 1
    ray0: vec2<f32>,     // texel_ray's offset: ray_at's at texel 0's centre
    // Params the marches read, read once per pixel: on lavapipe a uniform read after a
    // texture load (a call LLVM cannot look through) is a per-lane gather each time
    ray_k: vec4<f32>,    // P.ray_kx, P.ray_ky, P.ray_cx, P.ray_cy (ray_at)
    bias: vec2<f32>,     // P.cos_bias, P.sin_bias
    inv_r2: f32,         // P.inv_r2
    size: vec2<f32>,     // P.width, P.height (march.wgsl in_image)
    center: vec2<f32>,   // AO-texel coordinates of the pixel centre
    view_dir: vec3<f32>, // unit vector from the point to the eye
    step_px: f32,        // march step, AO texels
    jit: f32,            // first step, in steps
    n_steps: f32,        // samples per march, a whole number (march.wgsl march_point)
};

// The view ray (z = -1) through AO-texel coordinates q, texel centres at +0.5:
// affine in q (Params ray_*), one fused multiply-add per axis.
// In an orthographic view (ORTHO) the same map gives the ray's origin: x, y of the
// result, with the direction (0, 0, -1) for every ray.
fn ray_at(q: vec2<f32>) -> vec3<f32> {
    return vec3<f32>(fma(q.x, P.ray_kx, P.ray_cx), fma(q.y, P.ray_ky, P.ray_cy), -1.0);
}

// ray_at(fq + 0.5), the ray through the centre of texel fq, as one fma per axis from
// px.ray0 = ray_at((0.5, 0.5)).xy (the same ray, rounded once less).  The pixel's own
// point is on texel_ray of its own texel, so a sample at that texel has the same ray
// and sample_at's d is exactly 0 there.
fn texel_ray(px: Pixel, fq: vec2<f32>) -> vec3<f32> {
    return vec3<f32>(fma(fq.x, px.ray_k.x, px.ray0.x), fma(fq.y, px.ray_k.y, px.ray0.y), -1.0);
}

// ray_at(q) from the pixel's copy of the Params.
fn pixel_ray_at(px: Pixel, q: vec2<f32>) -> vec3<f32> {
    return vec3<f32>(fma(q.x, px.ray_k.x, px.ray_k.z), fma(q.y, px.ray_k.y, px.ray_k.w), -1.0);
}

// The point at view z on the ray `ray_at` gave: ray * -z, or (origin, z) orthographic.
fn point_on(ray: vec3<f32>, z: f32) -> vec3<f32> {
    if ORTHO {
        return vec3<f32>(ray.xy, z);
    }
    return ray * -z;
}

// |v|^2 as fma(x, x, fma(y, y, z * z)); the twin's dot3 rounds alike.
fn dot3(v: vec3<f32>) -> f32 {
    return fma(v.x, v.x, fma(v.y, v.y, v.z * v.z));
}

// Elevation direction of the face plane seen along the view ray `ray`: the
// plane through the pixel's point is cut by that ray, so perspective is
// accounted for (the original builds the tangent from dP/du, dP/dv the same
// way).  Where the ray runs parallel to the plane or misses it, the plane rises
// towards the ray itself.  Perspective: the plane meets the ray at hit = ray npos / k
// (k = n . ray) and pos = px.ray npos / k0 (k0 = n . px.ray), so hit - pos is
// (npos / k) (ray - kappa px.ray) with kappa = k / k0 = dot(px.nk, ray); npos / k > 0
// where kappa > 0 (both k < 0), and kappa <= 0 (k >= 0: the ray misses the plane)
// leaves the ray itself, so max(kappa, 0) gives both cases with no select.
// Orthographic: the ray starts at o = (ray.xy, 0) and runs along -z, and
// (hit - pos) * -k is (pos - o) k - dir (npos - n.o).
fn plane_dir(px: Pixel, ray: vec3<f32>) -> vec3<f32> {
    if ORTHO {
        let o = vec3<f32>(ray.xy, 0.0);
        let dir = vec3<f32>(0.0, 0.0, -1.0);
        let ko = -px.nrm.z;
        return select(dir, (px.pos - o) * ko - dir * (px.npos - dot(px.nrm, o)), ko < 0.0);
    }
    let kappa = max(fma(px.nk.x, ray.x, fma(px.nk.y, ray.y, -px.nk.z)), 0.0);  // ray z = -1
    return fma(vec3<f32>(-kappa), px.ray, ray);
}

// sin of the elevation of a direction t above the view plane.
fn sin_elevation(t: vec3<f32>) -> f32 {
    return t.z * inverseSqrt(max(dot3(t), 1e-30));
}

#include "hbao_horizon.wgsl"
#include "hbao_sectors.wgsl"
#include "hbao_gtao.wgsl"

// The layer probe (LayerProbePass) marches every STRIDE-th AO texel along each axis
// and writes texel STRIDE * i at i (params.LAYER_PROBE_STRIDE); the AO pass has 1.
override STRIDE: u32 = 1u;

@compute @workgroup_size(WORKGROUP_SIZE, WORKGROUP_SIZE)
fn main(
    @builtin(global_invocation_id) global_id: vec3<u32>,
    @builtin(workgroup_id) wg: vec3<u32>,
    @builtin(local_invocation_id) local: vec3<u32>,
) {
    let gid = invocation_texel(global_id, wg, local);  // march.wgsl: TILED, the tile list's
    let ip = vec2<i32>(gid * STRIDE);
    let op = vec2<i32>(gid);  // where its AO goes: ip itself but in the probe
    if f32(ip.x) >= P.width || f32(ip.y) >= P.height {
        return;
    }
    let g = textureLoad(gbuf, ip * i32(RES_FACTOR), 0);  // the AO texel's source texel
    if is_background(g) {
        textureStore(ao_out, op, vec4<f32>(1.0));
        return;
    }
    var px: Pixel;
    px.center = vec2<f32>(ip) + 0.5;
    px.ray_k = vec4<f32>(P.ray_kx, P.ray_ky, P.ray_cx, P.ray_cy);
    px.bias = vec2<f32>(P.cos_bias, P.sin_bias);
    px.inv_r2 = P.inv_r2;
    px.size = vec2<f32>(P.width, P.height);
    px.ray0 = pixel_ray_at(px, vec2<f32>(0.5)).xy;
    px.ray = texel_ray(px, vec2<f32>(ip));
    px.pos = point_on(px.ray, load_r32(zbuf, ip));
    px.nrm = g.xyz;
    px.npos = dot(px.nrm, px.pos);
    // k0 = n . px.ray < 0 for a normal facing the camera; at most -K0_MIN, so a pixel seen
    // edge-on (k0 = 0, or just above it after the normal's rounding) gets a finite nk:
    // the face plane tilted by at most K0_MIN radians (tests/gpu/test_hard_cases.py,
    // test_surface_edge_on_to_the_camera and the grazing-floor cases)
    let k0 = fma(px.nrm.x, px.ray.x, fma(px.nrm.y, px.ray.y, -px.nrm.z));
    px.nk = px.nrm / min(k0, -K0_MIN);

    let r_px = projected_radius(px.pos.z);
    if !(r_px >= 1.0) {
        textureStore(ao_out, op, vec4<f32>(1.0));
        return;
    }
    px.n_steps = f32(min(STEPS, u32(r_px)));
    px.step_px = r_px / px.n_steps;

    let rj = rotation_jitter(vec2<u32>(ip), noise_tex);
    px.jit = rj.y;
    px.view_dir = normalize(-px.pos);
    if ORTHO {
        px.view_dir = vec3<f32>(0.0, 0.0, 1.0);
    }

    var state = first_slice(rj.x);
    var total = 0.0;
    var wsum = 0.0;
    for (var k = 0u; k < DIRECTIONS / 2u; k++) {
        let sd = slice_direction(k, state);
        let dir_px = sd.xy;
        state = vec4<f32>(sd.zw, state.zw);
        if ESTIMATOR == 0u && LAYERS == 2u {
            total += march_sectors(px, dir_px);
            total += march_sectors(px, -dir_px);
        } else if ESTIMATOR == 0u {
            total += march_hbao(px, dir_px);
            total += march_hbao(px, -dir_px);
        } else {
            let sl = gtao_slice(px, dir_px);
            total += sl.x;
            wsum += sl.y;
        }
    }
    var ao: f32;
    if ESTIMATOR == 0u {
        ao = 1.0 - P.strength * total / (f32(DIRECTIONS) * (1.0 - P.sin_bias));
    } else {
        ao = 1.0 - P.strength * (1.0 - total / wsum);
    }
    textureStore(ao_out, op, vec4<f32>(clamp(ao, 0.0, 1.0)));
}

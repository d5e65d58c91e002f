// HBAO compute pass.  One invocation per pixel: march DIRECTIONS screen-space
// directions (groups of 4 orthogonal ones, as pairs of opposite directions =
// slices) for up to STEPS samples each, and integrate the horizon either the
// original HBAO way (uniform, solid angle; Bavoil et al. 2008) or the GTAO way
// (cosine-weighted; Jimenez et al. 2016).  Switched-off effects are `override`
// constants, so the compiler removes their code.
// Twin: hbao_wgpu/validation/twin.py, hbao() and the functions named as here.
#include "march.wgsl"

override SNAP: bool = true;        // snap samples to texel centres
override ATTENUATION: bool = true; // W(r) = 1 - r^2 / R^2
override ESTIMATOR: u32 = 0u;      // 0: HBAO (uniform), 1: GTAO (cosine)
override LAYERS: u32 = 1u;         // depth layers marched (Settings.layers)

@group(1) @binding(0) var gbuf: texture_2d<f32>;
@group(1) @binding(1) var noise_tex: texture_2d<f32>;
@group(1) @binding(2) var ao_out: texture_storage_2d<r32float, write>;
@group(1) @binding(3) var zbuf2: texture_2d<f32>;  // layer 2's view z (LAYERS = 2; 0 = nothing behind)

// Two layers (LAYERS = 2).  Each sample texel offers two occluder candidates: the
// visible point (layer 1) and the nearest point at least layer_separation behind it
// (layer 2, depth-peeled: wgsl/gbuffer_peel.wgsl).  The horizon takes the highest
// candidate that lies within the radius: where layer 1 is beyond R (an object well in
// front of the pixel) the surface behind it still occludes, and occluders the camera
// cannot see (under an overhang, the lower half of a sphere) are found in layer 2.
// What it estimates: horizon-based AO over the union of the two layers' points.  Where
// it still differs from ray-traced truth: (1) surfaces less than layer_separation
// behind layer 1 and third layers are never seen; (2) it is still a horizon: below the
// highest candidate everything counts as occluded, so the gap between a thin object
// and the surface behind it stays occluded (a slab test would need each layer-1
// point's thickness, which the peel gives only as an upper bound z1 - z2);
// (3) off-screen occluders are missing as with one layer (no guard band).
// Twin: hbao_wgpu/validation/twin.py, the same names, layer 2 in _steps.

// What every march of one pixel shares, computed once per pixel.
struct Pixel {
    pos: vec3<f32>,      // view position of the pixel's point
    nrm: vec3<f32>,      // its unit normal, facing the camera
    npos: f32,           // dot(nrm, pos): the face plane's offset
    center: vec2<f32>,   // AO-texel coordinates of the pixel centre
    view_dir: vec3<f32>, // unit vector from the point to the eye
    step_px: f32,        // march step, AO texels
    jit: f32,            // first step, in steps
    n_steps: u32,
};

// The view ray (z = -1) through AO-texel coordinates q, texel centres at +0.5:
// affine in q (Params ray_*), one fused multiply-add per axis.
// In an orthographic view (ORTHO) the same map gives the ray's origin: x, y of the
// result, with the direction (0, 0, -1) for every ray.
fn ray_at(q: vec2<f32>) -> vec3<f32> {
    return vec3<f32>(q.x * P.ray_kx + P.ray_cx, q.y * P.ray_ky + P.ray_cy, -1.0);
}

// The point at view z on the ray `ray_at` gave: ray * -z, or (origin, z) orthographic.
fn point_on(ray: vec3<f32>, z: f32) -> vec3<f32> {
    if ORTHO {
        return vec3<f32>(ray.xy, z);
    }
    return ray * -z;
}

// Elevation direction of the face plane seen along the view ray `ray`: the
// plane through the pixel's point is cut by that ray, so perspective is
// accounted for (the original builds the tangent from dP/du, dP/dv the same
// way).  Where the ray runs parallel to the plane or misses it, the plane rises
// towards the ray itself.  Orthographic: the ray starts at o = (ray.xy, 0) and runs
// along -z, and (hit - pos) * -k is (pos - o) k - dir (npos - n.o).
fn plane_dir(px: Pixel, ray: vec3<f32>) -> vec3<f32> {
    if ORTHO {
        let o = vec3<f32>(ray.xy, 0.0);
        let dir = vec3<f32>(0.0, 0.0, -1.0);
        let ko = -px.nrm.z;
        if ko < 0.0 {
            return (px.pos - o) * ko - dir * (px.npos - dot(px.nrm, o));
        }
        return dir;
    }
    let k = dot(px.nrm, ray);
    if k < 0.0 {
        return px.pos * k - ray * px.npos;  // (hit - pos) * -k, same direction as hit - pos
    }
    return ray;
}

// sin of the elevation of a direction t above the view plane.
fn sin_elevation(t: vec3<f32>) -> f32 {
    return t.z * inverseSqrt(max(dot(t, t), 1e-30));
}

// Step i of a march (the loop head both estimators share; twin: _steps).
// stop: the sample left the image, which ends the march; use_it: inside and not
// background; ray: the view ray through the (snapped) sample point; d: its offset
// from the pixel's point, dist2 = |d|^2.
struct Step {
    ray: vec3<f32>,
    d: vec3<f32>,
    dist2: f32,
    stop: bool,
    use_it: bool,
    d2: vec3<f32>,  // LAYERS = 2: the layer-2 point's offset, |d2|^2, and whether there is one
    dist2_2: f32,
    use2: bool,
};

fn march_step(px: Pixel, dir_px: vec2<f32>, i: u32) -> Step {
    var st: Step;
    let q = px.center + dir_px * ((f32(i) + px.jit) * px.step_px);
    let texel = vec2<i32>(floor(q));
    st.stop = !(texel.x >= 0 && texel.y >= 0 && f32(texel.x) < P.width && f32(texel.y) < P.height);
    st.use_it = false;
    st.use2 = false;
    if st.stop {
        return st;
    }
    let z = textureLoad(zbuf, texel, 0).x;
    if z == 0.0 {
        return st;  // background never occludes (and layer 2 is empty where layer 1 is)
    }
    var at = q;
    if SNAP {
        at = vec2<f32>(texel) + 0.5;  // the depth read belongs to the texel centre
    }
    st.ray = ray_at(at);
    st.d = point_on(st.ray, z) - px.pos;
    st.dist2 = dot(st.d, st.d);
    st.use_it = true;
    if LAYERS == 2u {
        let z2 = textureLoad(zbuf2, texel, 0).x;
        st.use2 = z2 != 0.0;
        st.d2 = point_on(st.ray, z2) - px.pos;
        st.dist2_2 = dot(st.d2, st.d2);
    }
    return st;
}

// sin of the biased horizon to start from, and sin of the tangent itself, along
// dir_px: sin(min(t + bias, 90 deg)) by the angle-sum rule, with no inverse
// trigonometry (t is the tangent's elevation).
fn tangent_sines(px: Pixel, dir_px: vec2<f32>) -> vec2<f32> {
    let t = plane_dir(px, ray_at(px.center + dir_px));
    let len2 = dot(t, t);
    var sin_t = 0.0;
    var cos_t = 1.0;
    if len2 > 0.0 {
        let inv = inverseSqrt(len2);
        sin_t = t.z * inv;
        cos_t = length(t.xy) * inv;
    }
    var sin_h = sin_t * P.cos_bias + cos_t * P.sin_bias;
    if cos_t * P.cos_bias - sin_t * P.sin_bias <= 0.0 {
        sin_h = 1.0;  // t + bias reaches 90 degrees
    }
    return vec2<f32>(sin_h, sin_t);
}

// HBAO along one direction: sum of W(r) * (sin h_i - sin h_(i-1)) over the
// samples that raise the horizon, starting at the biased tangent angle.
fn march_hbao(px: Pixel, dir_px: vec2<f32>) -> f32 {
    let sines = tangent_sines(px, dir_px);
    var sin_h = sines.x;
    let sin_t = sines.y;
    var ao = 0.0;
    for (var i = 0u; i < px.n_steps; i++) {
        let st = march_step(px, dir_px, i);
        if st.stop {
            break;
        }
        let use1 = st.use_it && st.dist2 > 0.0 && st.dist2 * P.inv_r2 < 1.0;
        // layer 2 only under a usable layer-1 texel other than the centre (as in march_gtao)
        let use2 = LAYERS == 2u && st.use2 && st.dist2 > 0.0 && st.dist2_2 > 0.0 && st.dist2_2 * P.inv_r2 < 1.0;
        if !use1 && !use2 {
            continue;  // background, the centre texel itself, or beyond the radius
        }
        var corr = 0.0;
        if SNAP {
            // a snapped sample sits off the march line, in another azimuth, where the
            // plane's elevation differs from the tangent's: subtracting it (and adding
            // the tangent's back) keeps samples on the plane itself from occluding
            corr = sin_t - sin_elevation(plane_dir(px, st.ray));
        }
        var sin_s = -2.0;
        var dist2 = st.dist2;
        if use1 {
            sin_s = st.d.z * inverseSqrt(st.dist2);
            if SNAP {
                sin_s += corr;
            }
        }
        if use2 {
            // the higher of the two candidates within R is the horizon sample
            var s2 = st.d2.z * inverseSqrt(st.dist2_2);
            if SNAP {
                s2 += corr;
            }
            if s2 > sin_s {
                sin_s = s2;
                dist2 = st.dist2_2;
            }
        }
        if sin_s > sin_h {
            var w = 1.0;
            if ATTENUATION {
                w = 1.0 - dist2 * P.inv_r2;
            }
            ao += w * (sin_s - sin_h);
            sin_h = sin_s;
        }
    }
    return ao;
}

// GTAO along one direction: the largest cosine between the view vector and a
// sample, each sample blended towards low_cos by its falloff weight.
// As in march_hbao, a snapped sample sits off the slice, where the face plane
// itself lies above the slice's horizon low_cos: its cosine is corrected by the
// plane's, so a flat floor is open at any view angle
// (tests/gpu/test_hard_cases.py, the flat-floor cases).
fn march_gtao(px: Pixel, dir_px: vec2<f32>, low_cos: f32) -> f32 {
    var hc = low_cos;
    for (var i = 0u; i < px.n_steps; i++) {
        let st = march_step(px, dir_px, i);
        if st.stop {
            break;
        }
        if !st.use_it || st.dist2 <= 0.0 {
            continue;
        }
        hc = max(hc, gtao_candidate(px, st.ray, st.d, st.dist2, low_cos));
        if LAYERS == 2u && st.use2 && st.dist2_2 > 0.0 {
            // layer 2's candidate, blended by its own falloff: the horizon is the higher
            hc = max(hc, gtao_candidate(px, st.ray, st.d2, st.dist2_2, low_cos));
        }
    }
    return hc;
}

// march_gtao's horizon cosine of one sample point at offset d (|d|^2 = dist2) on the
// view ray `ray`, blended towards low_cos by its falloff weight.
fn gtao_candidate(px: Pixel, ray: vec3<f32>, d: vec3<f32>, dist2: f32, low_cos: f32) -> f32 {
    var w: f32;
    if ATTENUATION {
        w = max(1.0 - dist2 * P.inv_r2, 0.0);
    } else {
        w = select(0.0, 1.0, dist2 * P.inv_r2 < 1.0);
    }
    var cos_s = dot(d, px.view_dir) * inverseSqrt(dist2);
    if SNAP {
        let t = plane_dir(px, ray);
        cos_s += low_cos - dot(t, px.view_dir) * inverseSqrt(max(dot(t, t), 1e-30));
    }
    return mix(low_cos, cos_s, w);
}

// Cosine-weighted visible arc of one slice side, horizon angle h, normal angle n.
fn gtao_arc(h: f32, n: f32, cos_n: f32) -> f32 {
    return (cos_n + 2.0 * h * sin(n) - cos(2.0 * h - n)) * 0.25;
}

// One GTAO slice (direction dir_px and its opposite): returns (weighted
// visible arc, weight).  Slices are evenly spaced in screen angle a, but the
// integral runs over the angle psi about the view vector: each is weighted by
// d psi / d a, so a flat floor is open up to the image edge
// (tests/gpu/test_hard_cases.py, the flat-floor cases).
fn gtao_slice(px: Pixel, dir_px: vec2<f32>) -> vec2<f32> {
    let view_dir = px.view_dir;
    // the slice's view-space direction: a pixel step (dx, dy) runs (dx / sx, -dy / sy)
    // in view units (sx, sy pixels per unit); px_aspect = sx / sy is exactly 1 for
    // square pixels, which leaves dir3 unit and its bits as they were
    var dir3 = vec3<f32>(dir_px.x, -dir_px.y * P.px_aspect, 0.0);
    if P.px_aspect != 1.0 {
        dir3 = normalize(dir3);
    }
    let ortho = dir3 - dot(dir3, view_dir) * view_dir;
    let axis = normalize(cross(ortho, view_dir));
    let proj_n = px.nrm - axis * dot(px.nrm, axis);
    let proj_len = length(proj_n);
    let cos_n = clamp(dot(proj_n, view_dir) / max(proj_len, 1e-20), -1.0, 1.0);
    let n = select(-1.0, 1.0, dot(ortho, proj_n) >= 0.0) * acos(cos_n);
    let hc0 = march_gtao(px, dir_px, cos(n + HALF_PI));
    let hc1 = march_gtao(px, -dir_px, cos(n - HALF_PI));
    let h1 = n + min(acos(clamp(hc0, -1.0, 1.0)) - n, HALF_PI);
    let h0 = n + max(-acos(clamp(hc1, -1.0, 1.0)) - n, -HALF_PI);
    let jac = view_dir.z / max(1.0 - dot(dir3, view_dir) * dot(dir3, view_dir), 1e-6);
    return vec2<f32>(jac * proj_len * (gtao_arc(h0, n, cos_n) + gtao_arc(h1, n, cos_n)), jac);
}

@compute @workgroup_size(WORKGROUP_SIZE, WORKGROUP_SIZE)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let ip = vec2<i32>(gid.xy);
    if f32(ip.x) >= P.width || f32(ip.y) >= P.height {
        return;
    }
    let g = textureLoad(gbuf, ip * i32(RES_FACTOR), 0);  // the AO texel's source texel
    if is_background(g) {
        textureStore(ao_out, ip, vec4<f32>(1.0));
        return;
    }
    var px: Pixel;
    px.center = vec2<f32>(ip) + 0.5;
    px.pos = point_on(ray_at(px.center), textureLoad(zbuf, ip, 0).x);
    px.nrm = g.xyz;
    px.npos = dot(px.nrm, px.pos);

    let r_px = projected_radius(px.pos.z);
    if !(r_px >= 1.0) {
        textureStore(ao_out, ip, vec4<f32>(1.0));
        return;
    }
    px.n_steps = min(STEPS, u32(r_px));
    px.step_px = r_px / f32(px.n_steps);

    let rj = rotation_jitter(gid.xy, noise_tex);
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
        if ESTIMATOR == 0u {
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
    textureStore(ao_out, ip, vec4<f32>(clamp(ao, 0.0, 1.0)));
}

// HBAO compute pass.  One invocation per pixel: march DIRECTIONS screen-space
// directions (groups of 4 orthogonal ones, as pairs of opposite directions =
// slices) for up to STEPS samples each, and integrate the horizon either the
// original HBAO way (uniform, solid angle; Bavoil et al. 2008) or the GTAO way
// (cosine-weighted; Jimenez et al. 2016).  Switched-off effects are `override`
// constants, so the compiler removes their code.
// Twin: hbao_wgpu/validation/twin.py, hbao() and the functions named as here.
#include "common.wgsl"

override DIRECTIONS: u32 = 8u;     // multiple of 4
override STEPS: u32 = 6u;          // samples per direction (at most)
override ROTATE: bool = true;      // per-pixel rotation of the direction set
override JITTER: bool = true;      // per-pixel offset of the first step
override SNAP: bool = true;        // snap samples to texel centres
override ATTENUATION: bool = true; // W(r) = 1 - r^2 / R^2
override ESTIMATOR: u32 = 0u;      // 0: HBAO (uniform), 1: GTAO (cosine)
override NOISE_SIZE: u32 = 64u;    // side of the tiled noise texture

const HALF_PI: f32 = 1.5707963267948966;

@group(1) @binding(0) var gbuf: texture_2d<f32>;
@group(1) @binding(1) var noise_tex: texture_2d<f32>;
@group(1) @binding(2) var ao_out: texture_storage_2d<r32float, write>;

struct Sample {
    pos: vec3<f32>,  // view-space position of the sample
    inside: bool,    // the sample's texel is inside the image
    valid: bool,     // inside and not background
};

// The G-buffer point under pixel coordinates q (texel centres at +0.5).
fn fetch_sample(q: vec2<f32>) -> Sample {
    var s: Sample;
    let texel = vec2<i32>(floor(q));
    s.inside = texel.x >= 0 && texel.y >= 0 && f32(texel.x) < P.width && f32(texel.y) < P.height;
    s.valid = false;
    if !s.inside {
        return s;
    }
    let z = textureLoad(zbuf, texel, 0).x;
    if z == 0.0 {
        return s;  // background never occludes
    }
    var at = q;
    if SNAP {
        at = vec2<f32>(texel) + 0.5;
    }
    let ndc = pixel_to_ndc(P, at);
    s.pos = view_pos(P, ndc.x, ndc.y, z);
    s.valid = true;
    return s;
}

// Elevation (above the view plane) of the surface's tangent along screen
// direction dir_px: the face plane through pos is cut by the view ray one
// pixel further along dir_px, so perspective is accounted for (the original
// builds the tangent from dP/du, dP/dv the same way).  Where that ray runs
// parallel to the plane or misses it, the plane rises towards the ray itself.
fn plane_dir(pos: vec3<f32>, nrm: vec3<f32>, q: vec2<f32>) -> vec3<f32> {
    let ndc = pixel_to_ndc(P, q);
    let ray = vec3<f32>(ndc.x * P.inv_p00, ndc.y * P.inv_p11, -1.0);
    let k = dot(nrm, ray);
    if k < 0.0 {
        return pos * k - ray * dot(nrm, pos);  // (hit - pos) * -k, same direction as hit - pos
    }
    return ray;
}

fn tangent_angle(pos: vec3<f32>, nrm: vec3<f32>, center: vec2<f32>, dir_px: vec2<f32>) -> f32 {
    let t = plane_dir(pos, nrm, center + dir_px);
    return atan2(t.z, length(t.xy));
}

// sin of the elevation that a point of the face plane under pixel q would have:
// a snapped sample sits off the march line, in another azimuth, where the
// plane's elevation differs from the tangent's; subtracting it (and adding the
// tangent's back) keeps samples on the plane itself from counting as occluders.
fn plane_sin(pos: vec3<f32>, nrm: vec3<f32>, q: vec2<f32>) -> f32 {
    let t = plane_dir(pos, nrm, q);
    return t.z * inverseSqrt(max(dot(t, t), 1e-30));
}

// Step i of a march (the loop head both estimators share; twin: _steps): the
// sample at pixel q, its offset d from the centre point and dist2 = |d|^2.
// stop: the sample left the image, which ends the march; use: inside and not
// background.
struct Step {
    q: vec2<f32>,
    d: vec3<f32>,
    dist2: f32,
    stop: bool,
    use_it: bool,
};

fn march_step(pos: vec3<f32>, center: vec2<f32>, dir_px: vec2<f32>, step_px: f32, jit: f32, i: u32) -> Step {
    var st: Step;
    st.q = center + dir_px * ((f32(i) + jit) * step_px);
    let s = fetch_sample(st.q);
    st.stop = !s.inside;
    st.use_it = s.valid;
    if s.valid {
        st.d = s.pos - pos;
        st.dist2 = dot(st.d, st.d);
    }
    return st;
}

// HBAO along one direction: sum of W(r) * (sin h_i - sin h_(i-1)) over the
// samples that raise the horizon, starting at the biased tangent angle.
fn march_hbao(pos: vec3<f32>, nrm: vec3<f32>, center: vec2<f32>, dir_px: vec2<f32>,
              step_px: f32, jit: f32, n_steps: u32) -> f32 {
    let tangent = tangent_angle(pos, nrm, center, dir_px);
    let sin_t = sin(tangent);
    var sin_h = sin(min(tangent + P.bias, HALF_PI));
    var ao = 0.0;
    for (var i = 0u; i < n_steps; i++) {
        let st = march_step(pos, center, dir_px, step_px, jit, i);
        if st.stop {
            break;
        }
        if !st.use_it {
            continue;
        }
        let d = st.d;
        let dist2 = st.dist2;
        let q = st.q;
        if dist2 <= 0.0 || dist2 * P.inv_r2 >= 1.0 {
            continue;  // the centre texel itself, or beyond the radius
        }
        var sin_s = d.z * inverseSqrt(dist2);
        if SNAP {
            sin_s += sin_t - plane_sin(pos, nrm, floor(q) + 0.5);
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
fn march_gtao(pos: vec3<f32>, nrm: vec3<f32>, view_dir: vec3<f32>, center: vec2<f32>, dir_px: vec2<f32>,
              step_px: f32, jit: f32, n_steps: u32, low_cos: f32) -> f32 {
    var hc = low_cos;
    for (var i = 0u; i < n_steps; i++) {
        let st = march_step(pos, center, dir_px, step_px, jit, i);
        if st.stop {
            break;
        }
        if !st.use_it {
            continue;
        }
        let d = st.d;
        let dist2 = st.dist2;
        let q = st.q;
        if dist2 <= 0.0 {
            continue;
        }
        var w: f32;
        if ATTENUATION {
            w = max(1.0 - dist2 * P.inv_r2, 0.0);
        } else {
            w = select(0.0, 1.0, dist2 * P.inv_r2 < 1.0);
        }
        var cos_s = dot(d, view_dir) * inverseSqrt(dist2);
        if SNAP {
            let t = plane_dir(pos, nrm, floor(q) + 0.5);
            cos_s += low_cos - dot(t, view_dir) * inverseSqrt(max(dot(t, t), 1e-30));
        }
        hc = max(hc, mix(low_cos, cos_s, w));
    }
    return hc;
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
fn gtao_slice(pos: vec3<f32>, nrm: vec3<f32>, view_dir: vec3<f32>, center: vec2<f32>, dir_px: vec2<f32>,
              step_px: f32, jit: f32, n_steps: u32) -> vec2<f32> {
    let dir3 = vec3<f32>(dir_px.x, -dir_px.y, 0.0);
    let ortho = dir3 - dot(dir3, view_dir) * view_dir;
    let axis = normalize(cross(ortho, view_dir));
    let proj_n = nrm - axis * dot(nrm, axis);
    let proj_len = length(proj_n);
    let cos_n = clamp(dot(proj_n, view_dir) / max(proj_len, 1e-20), -1.0, 1.0);
    let n = select(-1.0, 1.0, dot(ortho, proj_n) >= 0.0) * acos(cos_n);
    let hc0 = march_gtao(pos, nrm, view_dir, center, dir_px, step_px, jit, n_steps, cos(n + HALF_PI));
    let hc1 = march_gtao(pos, nrm, view_dir, center, -dir_px, step_px, jit, n_steps, cos(n - HALF_PI));
    let h1 = n + min(acos(clamp(hc0, -1.0, 1.0)) - n, HALF_PI);
    let h0 = n + max(-acos(clamp(hc1, -1.0, 1.0)) - n, -HALF_PI);
    let jac = view_dir.z / max(1.0 - dot(dir3, view_dir) * dot(dir3, view_dir), 1e-6);
    return vec2<f32>(jac * proj_len * (gtao_arc(h0, n, cos_n) + gtao_arc(h1, n, cos_n)), jac);
}

@compute @workgroup_size(WORKGROUP_SIZE, WORKGROUP_SIZE)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let px = vec2<i32>(gid.xy);
    if f32(px.x) >= P.width || f32(px.y) >= P.height {
        return;
    }
    let g = textureLoad(gbuf, px * i32(RES_FACTOR), 0);  // the AO texel's source texel
    if is_background(g) {
        textureStore(ao_out, px, vec4<f32>(1.0));
        return;
    }
    let center = vec2<f32>(px) + 0.5;
    let ndc = pixel_to_ndc(P, center);
    let pos = view_pos(P, ndc.x, ndc.y, textureLoad(zbuf, px, 0).x);
    let nrm = g.xyz;

    // View-space radius projected to pixels; early-out below one pixel.  Also clamped
    // to the image diagonal: farther samples all leave the image, and with a radius
    // beyond the image the first step did, ending every march (AO = 1 everywhere).
    let r_px = min(min(P.radius * P.proj_scale / -pos.z, P.max_radius_px), length(vec2<f32>(P.width, P.height)));
    if !(r_px >= 1.0) {
        textureStore(ao_out, px, vec4<f32>(1.0));
        return;
    }
    let n_steps = min(STEPS, u32(r_px));
    let step_px = r_px / f32(n_steps);

    let noise = textureLoad(noise_tex, vec2<i32>(gid.xy % vec2<u32>(NOISE_SIZE)), 0);
    var rot = 0.0;
    if ROTATE {
        rot = noise.x;
    }
    var jit = 1.0;
    if JITTER {
        jit = 0.1 + 0.9 * noise.y;
    }

    let groups = f32(DIRECTIONS / 4u);
    let view_dir = normalize(-pos);
    var total = 0.0;
    var wsum = 0.0;
    // Slices: direction k and its opposite k + 2 of each group of 4.
    for (var k = 0u; k < DIRECTIONS / 2u; k++) {
        let angle = HALF_PI * (f32(k % 2u) + (f32(k / 2u) + rot) / groups);
        let dir_px = vec2<f32>(cos(angle), sin(angle));
        if ESTIMATOR == 0u {
            total += march_hbao(pos, nrm, center, dir_px, step_px, jit, n_steps);
            total += march_hbao(pos, nrm, center, -dir_px, step_px, jit, n_steps);
        } else {
            let sl = gtao_slice(pos, nrm, view_dir, center, dir_px, step_px, jit, n_steps);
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
    textureStore(ao_out, px, vec4<f32>(clamp(ao, 0.0, 1.0)));
}

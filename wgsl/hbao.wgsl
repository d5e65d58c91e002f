// HBAO compute pass.  One invocation per pixel: march DIRECTIONS screen-space
// directions (groups of 4 orthogonal ones, as pairs of opposite directions =
// slices) for up to STEPS samples each, and integrate the horizon either the
// original HBAO way (uniform, solid angle; Bavoil et al. 2008) or the GTAO way
// (cosine-weighted; Jimenez et al. 2016).  Switched-off effects are `override`
// constants, so the compiler removes their code.
// Twin: hbao_wgpu/validation/twin.py, hbao() and the functions named as here.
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
override PAIR_LOADS: bool = true;   // march_horizon's stepping loop loads two samples at a time

@group(1) @binding(0) var gbuf: texture_2d<f32>;
@group(1) @binding(1) var noise_tex: texture_2d<f32>;
@group(1) @binding(2) var ao_out: texture_storage_2d<r32float, write>;
// LAYERS = 2: both layers' view z in one texel (x: layer 1, y: layer 2; 0 = nothing
// behind), wgsl/layer_pair.wgsl; never read with one layer (then bound to a 1x1 stand-in)
@group(1) @binding(3) var zpair: TexRG32;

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
//   that would have its back face in layer 2;
//   layer 2's object (a front face) R / 2 deep (params.UNKNOWN_DEPTH).
// Each covers the bins of sin h between its ends' elevations; a bin first covered by
// a sample (the samples march outward) adds W(r) of that sample's nearest point.
// What it estimates: HBAO's uniform AO with the falloff W over the union of those
// segments.  Where it still differs from ray-traced truth: (1) unknown depths are
// guesses: too deep darkens what lies behind an object (the city's streets behind a
// house), too shallow opens gaps; (2) surfaces less than layer_separation behind layer
// 1 and third layers are never seen; (3) 32 bins quantise each direction's occlusion
// to 1/32 of its span, and a segment's W is that of its nearest point, not of each
// bin's own hit; (4) off-screen occluders are missing as with one layer.  GTAO keeps
// the horizon: per sample texel the higher candidate within R (the cosine-weighted
// bins would cost an acos per segment end); below it everything counts as occluded.
// Twin: hbao_wgpu/validation/twin.py, the same names, layer 2 in _steps.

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

// The sample of a march at q, texel fq = floor(q) inside the image (the loop head is
// march.wgsl march_point / in_image; twin: _steps).  use_it: not background; ray:
// the view ray through the (snapped) sample point; d: its offset from the pixel's
// point, dist2 = |d|^2: a product and a difference, not an fma, so d is exactly 0 at
// the pixel's own texel (same ray, same z as px.pos), which the estimators skip.
// The marches are straight-line code around the one `break`: lavapipe runs both
// sides of a branch for its SIMD lanes anyway, so select() stands in for `continue`
// and `if` blocks (docs/performance.md has what that saved).
struct Step {
    ray: vec3<f32>,
    d: vec3<f32>,
    dist2: f32,
    use_it: bool,
    d2: vec3<f32>,  // LAYERS = 2: the layer-2 point's offset, |d2|^2, and whether there is one
    dist2_2: f32,
    use2: bool,
    z: f32,   // LAYERS = 2: layer 1's view z, and layer 2's as stored (the sign is its facing)
    z2: f32,
};

// What a sample loads (sample_load) for its arithmetic (sample_step): march_horizon
// makes a whole group's loads before any of their arithmetic.
struct Texel {
    q: vec2<f32>,   // the sample point
    fq: vec2<f32>,  // its texel (DEPTH_MIPS: the level's texel)
    z: f32,         // view z there, 0 for background or a sample masked out
    z2: f32,        // LAYERS = 2: layer 2's view z as stored (the sign is its facing)
};

// inside = false: the sample counts as background (z = 0), whatever its texel (or the
// texture's answer off the image) holds; march_horizon's loops load such samples, masked.
fn sample_load(px: Pixel, q: vec2<f32>, fq_image: vec2<f32>, inside: bool) -> Texel {
    var tx: Texel;
    tx.q = q;
    let at = sample_texel(q - px.center, fq_image);  // DEPTH_MIPS: the level's texel (depth_mips_read.wgsl)
    tx.fq = at.xy;
    tx.z2 = 0.0;
    if LAYERS == 2u && !LAYER2_EMPTY && !DEPTH_MIPS {  // one load for both layers
        let zz = select(vec2<f32>(0.0), load_rg32(zpair, vec2<i32>(tx.fq)), inside);
        tx.z = zz.x;
        tx.z2 = zz.y;
    } else {
        tx.z = select(0.0, load_depth(tx.fq, u32(at.z)), inside);
        if LAYERS == 2u && !LAYER2_EMPTY {
            tx.z2 = select(0.0, load_rg32(zpair, vec2<i32>(tx.fq)).y, inside);
        }
    }
    return tx;
}

// The sample's point and offset from what sample_load loaded.
fn sample_step(px: Pixel, tx: Texel) -> Step {
    var st: Step;
    st.ray = pixel_ray_at(px, tx.q);
    if SNAP {
        st.ray = texel_ray(px, tx.fq);  // the depth read belongs to the texel centre
    }
    st.d = point_on(st.ray, tx.z) - px.pos;
    st.dist2 = dot3(st.d);
    st.use_it = tx.z != 0.0;  // background never occludes (and layer 2 is empty where layer 1 is)
    if LAYERS == 2u {
        st.z = tx.z;
        st.z2 = tx.z2;
        st.use2 = st.use_it && st.z2 != 0.0;
        st.d2 = point_on(st.ray, -abs(st.z2)) - px.pos;  // > 0 stored: a back face (gbuffer_peel.wgsl)
        st.dist2_2 = dot3(st.d2);
    }
    return st;
}

// One sample, loaded and worked out at once (march_sectors' loop).
fn sample_at(px: Pixel, q: vec2<f32>, fq_image: vec2<f32>, inside: bool) -> Step {
    return sample_step(px, sample_load(px, q, fq_image, inside));
}

// sin of the biased horizon to start from, and sin of the tangent itself, along
// dir_px: sin(min(t + bias, 90 deg)) by the angle-sum rule, with no inverse
// trigonometry (t is the tangent's elevation).
fn tangent_sines(px: Pixel, dir_px: vec2<f32>) -> vec2<f32> {
    let t = plane_dir(px, pixel_ray_at(px, px.center + dir_px));
    let len2 = dot(t, t);
    let inv = inverseSqrt(len2);
    let sin_t = select(0.0, t.z * inv, len2 > 0.0);
    let cos_t = select(1.0, length(t.xy) * inv, len2 > 0.0);
    // 1 where t + bias reaches 90 degrees
    let cb = px.bias.x;
    let sb = px.bias.y;
    let sin_h = select(sin_t * cb + cos_t * sb, 1.0, cos_t * cb - sin_t * sb <= 0.0);
    return vec2<f32>(sin_h, sin_t);
}

// sin of the face plane's elevation seen along the sample's view ray (SNAP), else 0.
fn plane_sine(px: Pixel, ray: vec3<f32>) -> f32 {
    if !SNAP {
        return 0.0;
    }
    return sin_elevation(plane_dir(px, ray));
}

// One sample of march_hbao: the horizon sine h and the sum ao after it.  Background,
// the centre texel itself and points beyond the radius never occlude (one layer only:
// two-layer HBAO marches sectors, march_sectors).
fn hbao_sample(px: Pixel, st: Step, h: f32, ao: f32) -> vec2<f32> {
    let x = st.dist2 * px.inv_r2;  // (r / R)^2
    let used = st.use_it && st.dist2 > 0.0 && x < 1.0;
    // e = d.z / |d| - plane_sine: with SNAP over one division, (d.z |t| - t.z |d|) /
    // (|d| |t|), t = plane_dir (sqrt and division are lavapipe's costliest steps)
    // (|t| = 0 only at the pixel's own texel, which `used` leaves out)
    let len_d = sqrt(st.dist2);
    var e = st.d.z / len_d;
    if SNAP {
        let t = plane_dir(px, st.ray);
        let len_t = sqrt(dot3(t));
        e = fma(st.d.z, len_t, -t.z * len_d) / (len_d * len_t);
    }
    let rise = used && e > h;
    var w = 1.0;
    if ATTENUATION {
        w = 1.0 - x;
    }
    return vec2<f32>(select(h, e, rise), select(ao, fma(w, e - h, ao), rise));
}

// HBAO along one direction: sum of W(r) * (sin h_i - sin h_(i-1)) over the
// samples that raise the horizon, starting at the biased tangent angle.
// With SNAP a snapped sample sits off the march line, in another azimuth, where the
// face plane's elevation differs from the tangent's: each sample's sine is taken
// relative to the plane's along its own ray (plane_sine) and the horizon relative
// to the tangent's, so samples on the plane itself never occlude
// (tests/gpu/test_hard_cases.py, the flat-floor cases).
fn march_hbao(px: Pixel, dir_px: vec2<f32>) -> f32 {
    let sines = tangent_sines(px, dir_px);
    var h = sines.x;  // sin of the horizon so far (SNAP: minus sin of the tangent)
    if SNAP {
        h -= sines.y;
    }
    return march_horizon(px, dir_px, vec2<f32>(h, 0.0), 0.0).y;
}

// One sample of a horizon march: march_hbao's (h, ao) or march_gtao's (horizon
// cosine, unused) after it (ESTIMATOR is a constant: one branch is compiled).
fn horizon_sample(px: Pixel, st: Step, acc: vec2<f32>, low_cos: f32) -> vec2<f32> {
    if ESTIMATOR == 0u {
        return hbao_sample(px, st, acc.x, acc.y);
    }
    return vec2<f32>(gtao_sample(px, st, low_cos, acc.x), 0.0);
}

// The march loop of march_hbao and march_gtao from `acc` along dir_px, in two loop
// forms (march.wgsl, "Loop forms"), the same samples in the same order, so the same
// AO, bit for bit with SNAP (without it the compiler may round the unsnapped sample
// point an ulp apart; tests/gpu/test_march.py, test_loop_forms_agree):
// STEPS <= UNROLL_STEPS, a loop of STEPS samples, each masked by `inside`; else
// samples in pairs, the second masked, the loop ending at the first texel off the image
// (PAIR_LOADS; without it one sample a step, its load and arithmetic together: the
// form published GPU implementations use, Renderer(forms='gpu')).
// Both make their loads before the arithmetic of those samples (sample_load, then
// sample_step), the unrolled form all STEPS of them: with sampled reads a load on
// lavapipe is a call that the shader spills its live values around, and loads first
// leave only the loop head live across the calls (docs/performance.md, "Loop forms",
// has the forms measured against it).
fn march_horizon(px: Pixel, dir_px: vec2<f32>, acc0: vec2<f32>, low_cos: f32) -> vec2<f32> {
    var acc = acc0;
    if STEPS <= UNROLL_STEPS {
        var tx: array<Texel, MAX_STEPS>;
        for (var i = 0u; i < STEPS; i++) {
            let q = march_point(px.center, dir_px, f32(i), px.jit, px.step_px);
            let fq = floor(q);
            let inside = f32(i) < px.n_steps && in_image(fq, px.size);
            tx[i] = sample_load(px, q, fq, inside);
        }
        for (var i = 0u; i < STEPS; i++) {
            acc = horizon_sample(px, sample_step(px, tx[i]), acc, low_cos);
        }
        return acc;
    }
    if !PAIR_LOADS {
        for (var i = 0.0; i < px.n_steps; i += 1.0) {
            let q = march_point(px.center, dir_px, i, px.jit, px.step_px);
            let fq = floor(q);
            if !in_image(fq, px.size) {
                break;
            }
            acc = horizon_sample(px, sample_at(px, q, fq, true), acc, low_cos);
        }
        return acc;
    }
    for (var i = 0.0; i < px.n_steps; i += 2.0) {
        let qa = march_point(px.center, dir_px, i, px.jit, px.step_px);
        let fqa = floor(qa);
        if !in_image(fqa, px.size) {
            break;
        }
        let qb = march_point(px.center, dir_px, i + 1.0, px.jit, px.step_px);
        let fqb = floor(qb);
        let b_inside = i + 1.0 < px.n_steps && in_image(fqb, px.size);
        let ta = sample_load(px, qa, fqa, true);  // both loads before either sample's arithmetic
        let tb = sample_load(px, qb, fqb, b_inside);
        acc = horizon_sample(px, sample_step(px, ta), acc, low_cos);
        acc = horizon_sample(px, sample_step(px, tb), acc, low_cos);
    }
    return acc;
}

// Sectors (LAYERS = 2, HBAO): the elevation range above the biased tangent, sin h from
// sin_h0 to 1, in SECTORS bins uniform in sin h (uniform in the HBAO measure); a u32
// holds which are occluded (the visibility bitmask of Therrien, Levesque and Gilet,
// "Screen Space Indirect Lighting with Visibility Bitmasks", 2023).
const SECTORS: u32 = 32u;

// One sample texel's view ray as a line through the occluders behind it: the point
// at t (view-z units behind layer 1) is d + t back (back: the view ray itself, or -z
// orthographic), at squared distance n2(t) = a t^2 + 2 hb t + |d|^2 from the pixel's
// point; R's sphere cuts it at tn -+ half (tn: its point nearest the pixel's point).
// Both layers' segments lie on this one line, so they share it.  Twin: _Line.
struct Line {
    dz: f32,    // d.z: the point's z at t is dz - t
    a: f32,     // |back|^2
    hb2: f32,   // 2 hb
    dist2: f32, // |d|^2
    tn: f32,
    half: f32,  // 0 where the line misses the sphere (then no segment has a length)
    off: f32,   // the bin of sine s is floor(s * k + off): see march_sectors
};

fn line_of(st: Step, r2: f32, off: f32) -> Line {
    var back = st.ray;
    if ORTHO {
        back = vec3<f32>(0.0, 0.0, -1.0);
    }
    let a = dot3(back);
    let hb = dot(st.d, back);
    let inv_a = 1.0 / a;
    let disc = fma(hb, hb, -a * (st.dist2 - r2));
    return Line(st.d.z, a, hb + hb, st.dist2, -hb * inv_a, sqrt(max(disc, 0.0)) * inv_a, off);
}

// n2(t) of the line: two fused multiply-adds.
fn line_n2(ln: Line, t: f32) -> f32 {
    return fma(t, fma(ln.a, t, ln.hb2), ln.dist2);
}

// The bin edge nearest the elevation sine of the line's point at t, clamped to [0, 32].
fn line_bin(ln: Line, t: f32, k: f32) -> u32 {
    let s = (ln.dz - t) * inverseSqrt(max(line_n2(ln, t), 1e-30));
    return u32(i32(clamp(floor(fma(s, k, ln.off)), 0.0, f32(SECTORS))));
}

// The part of the line from t = start to t = end that lies within R: the bins it
// covers (between its ends' bin edges; a segment grazing the tangent plane covers
// none, so a flat floor stays open: tests/gpu/test_hard_cases.py) and W(r) at its
// point nearest the pixel's.  Bins [lo, hi) as two shifts: hi > lo keeps both shift
// amounts below 32 (a shift by 32 is not defined).
struct Segment {
    bits: u32,
    w: f32,
};

fn segment_bins(ln: Line, start: f32, end: f32, k: f32, use_it: bool, inv_r2: f32) -> Segment {
    let t0 = max(ln.tn - ln.half, start);
    let t1 = min(ln.tn + ln.half, end);
    let b0 = line_bin(ln, t0, k);
    let b1 = line_bin(ln, t1, k);
    let lo = min(b0, b1);
    let hi = max(b0, b1);
    let bits = (0xffffffffu >> (SECTORS - hi)) & (0xffffffffu << lo);
    var seg = Segment(select(0u, bits, use_it && t1 > t0 && hi > lo), 1.0);
    if ATTENUATION {
        seg.w = 1.0 - line_n2(ln, clamp(ln.tn, t0, t1)) * inv_r2;
    }
    return seg;
}

// HBAO over two layers as sectors: each sample texel's occluders are segments of its
// view ray (hbao.wgsl, "Two layers"); a bin first covered by a sample adds that
// sample's W(r) times the bin's width, so the samples, marching outward, give each
// bin the weight of its nearest occluder as march_hbao gives each horizon rise.
// Straight-line code per sample (select, no branch; see struct Step).  The bin of an
// elevation sine s (plus the snap correction of march_hbao, sines.y - plane_sine) is
// round((s + corr - sin_h0) k), k = SECTORS / (1 - sin_h0) bins per unit of sin h:
// floor(s k + off) with off = (sines.y - sin_h0) k + 0.5 per direction, minus
// plane_sine k per sample.
fn march_sectors(px: Pixel, dir_px: vec2<f32>) -> f32 {
    let sines = tangent_sines(px, dir_px);
    let sin_h0 = sines.x;
    let open = sin_h0 < 1.0;  // else the biased tangent is vertical: nothing to occlude
    let k = f32(SECTORS) / select(1.0, 1.0 - sin_h0, open);
    var off0 = fma(-sin_h0, k, 0.5);
    if SNAP {
        off0 = fma(sines.y, k, off0);
    }
    // the constants the loop uses, read once: a uniform read in the loop is made per
    // lane and per sample on lavapipe (it cannot move it past the texel fetch)
    let radius = P.radius;
    let r2 = radius * radius;
    let inv_r2 = P.inv_r2;
    var mask = 0u;
    var ao = 0.0;
    for (var i = 0.0; i < px.n_steps; i += 1.0) {
        let q = march_point(px.center, dir_px, i, px.jit, px.step_px);
        let fq = floor(q);
        if !in_image(fq, px.size) {
            break;
        }
        let st = sample_at(px, q, fq, true);
        let use_it = st.use_it && st.dist2 > 0.0;  // not background, not the centre texel
        let ln = line_of(st, r2, fma(-plane_sine(px, st.ray), k, off0));
        // layer 1's object: it ends at layer 2 where that is its back face; else it is
        // at most layer_separation thick (a closed object's back face would be in
        // layer 2), taken as THIN R before a front face and LONE R with nothing behind.
        // A front face behind starts an object of unknown depth, taken as DEEP R
        // (params.THIN_LAYER, LONE_LAYER, UNKNOWN_DEPTH; hbao.wgsl, "Two layers").
        let front2 = st.z2 < 0.0;
        let t2 = st.z + abs(st.z2);  // layer 2's t: z1 - (its view z, stored negated or not)
        let depth = select(select(LONE * radius, THIN * radius, front2), t2, st.z2 > 0.0);
        let seg = segment_bins(ln, 0.0, depth, k, use_it, inv_r2);
        ao = fma(seg.w, f32(i32(countOneBits(seg.bits & ~mask))), ao);
        mask |= seg.bits;
        let seg2 = segment_bins(ln, t2, fma(DEEP, radius, t2), k, use_it && front2, inv_r2);
        ao = fma(seg2.w, f32(i32(countOneBits(seg2.bits & ~mask))), ao);
        mask |= seg2.bits;
    }
    return select(0.0, ao * (1.0 - sin_h0) / f32(SECTORS), open);
}

// One sample of march_gtao: the horizon cosine after it.
fn gtao_sample(px: Pixel, st: Step, low_cos: f32, hc: f32) -> f32 {
    let used = st.use_it && st.dist2 > 0.0;  // not background, not the centre texel
    var out = select(hc, max(hc, gtao_candidate(px, st.ray, st.d, st.dist2, low_cos)), used);
    if LAYERS == 2u {
        // layer 2's candidate, blended by its own falloff: the horizon is the higher
        let use2 = used && st.use2 && st.dist2_2 > 0.0;
        out = select(out, max(out, gtao_candidate(px, st.ray, st.d2, st.dist2_2, low_cos)), use2);
    }
    return out;
}

// GTAO along one direction: the largest cosine between the view vector and a
// sample, each sample blended towards low_cos by its falloff weight.
// What it estimates: without attenuation, cosine AO with a hard radius R; with it,
// cosine AO along curved rays (the ray tracer's 'cosine_curved'): a direction with
// cosine u to the view vector counts as occluded iff a sample at distance r has
// low + W(r) (cos - low) > u, i.e. lies between the eye's ray and the curve
// cos(theta(r)) = low + (u - low) / W(r), which leaves along the direction and bends
// towards the eye.  Neither cosine AO with W (each ray weighted by its own hit's W)
// nor the hard radius: the blend shrinks the occluded arc towards the tangent plane
// (more open than cosine AO with W on every scene measured; docs/validation.md, "What
// GTAO with attenuation estimates"; tests/accuracy/test_gtao_estimand.py).
// As in march_hbao, a snapped sample sits off the slice, where the face plane
// itself lies above the slice's horizon low_cos: its cosine is corrected by the
// plane's, so a flat floor is open at any view angle
// (tests/gpu/test_hard_cases.py, the flat-floor cases).
// The loop: march_horizon, as march_hbao's.
fn march_gtao(px: Pixel, dir_px: vec2<f32>, low_cos: f32) -> f32 {
    return march_horizon(px, dir_px, vec2<f32>(low_cos, 0.0), low_cos).x;
}

// march_gtao's horizon cosine of one sample point at offset d (|d|^2 = dist2) on the
// view ray `ray`, blended towards low_cos by its falloff weight: a blend in cosine
// space, not a weight on the occlusion (march_gtao says what that estimates).
fn gtao_candidate(px: Pixel, ray: vec3<f32>, d: vec3<f32>, dist2: f32, low_cos: f32) -> f32 {
    var w: f32;
    if ATTENUATION {
        w = max(1.0 - dist2 * px.inv_r2, 0.0);
    } else {
        w = select(0.0, 1.0, dist2 * px.inv_r2 < 1.0);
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

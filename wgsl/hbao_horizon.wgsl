// The HBAO pass (hbao.wgsl): a march's samples (what each loads, its point and offset)
// and the horizon estimator of Bavoil et al. 2008 over them (march_hbao, march_horizon).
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

// The HBAO pass (hbao.wgsl): the GTAO estimator of Jimenez et al. 2016 (ESTIMATOR = 1),
// the cosine-weighted horizon integral per slice (march_gtao, gtao_slice).
// One sample of march_gtao (one layer; two layers march gtao_sectors): the horizon
// cosine after it.
fn gtao_sample(px: Pixel, st: Step, low_cos: f32, hc: f32) -> f32 {
    let used = st.use_it && st.dist2 > 0.0;  // not background, not the centre texel
    return select(hc, max(hc, gtao_candidate(px, st.ray, st.d, st.dist2, low_cos)), used);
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
    let jac = view_dir.z / max(1.0 - dot(dir3, view_dir) * dot(dir3, view_dir), 1e-6);
    if LAYERS == 2u {
        // the side of -dir_px is the side of dir_px with the normal's angle mirrored
        let arcs = gtao_sectors(px, dir_px, n, cos_n) + gtao_sectors(px, -dir_px, -n, cos_n);
        return vec2<f32>(jac * proj_len * arcs, jac);
    }
    let hc0 = march_gtao(px, dir_px, cos(n + HALF_PI));
    let hc1 = march_gtao(px, -dir_px, cos(n - HALF_PI));
    let h1 = n + min(acos(clamp(hc0, -1.0, 1.0)) - n, HALF_PI);
    let h0 = n + max(-acos(clamp(hc1, -1.0, 1.0)) - n, -HALF_PI);
    return vec2<f32>(jac * proj_len * (gtao_arc(h0, n, cos_n) + gtao_arc(h1, n, cos_n)), jac);
}

// GTAO over two layers (LAYERS = 2): one slice side's visible arc from occupied sectors,
// as march_sectors does for HBAO.  The occluders under each sample texel are the same
// segments of its view ray (layer 1's object as hbao_sectors.wgsl layer1_depth gives
// it; layer 2's front-face object DEEP R deep), so the gap below an overhang or behind a
// thin part stays open: a horizon would count everything below it as occluded.  The
// side's angles h from the view vector, 0 to the tangent at m + pi/2 (m: the projected
// normal's angle, mirrored on the -dir side), are binned uniformly in the side's
// cosine-weighted arc gtao_arc(h, m), so each of the SECTORS bins weighs full / SECTORS
// and a bin first covered by a sample adds that sample's W (1 within R without
// attenuation), as in march_sectors.  With one segment from a horizon to the tangent
// this is gtao_arc at the horizon, the one-layer estimator.  Twin: twin/gtao.py
// gtao_sectors.
fn gtao_sectors(px: Pixel, dir_px: vec2<f32>, m: f32, cos_n: f32) -> f32 {
    let top = m + HALF_PI;
    let full = gtao_arc(top, m, cos_n);
    let open = top > 0.0 && full > 0.0;
    let k = f32(SECTORS) / select(1.0, full, open);
    let low_cos = cos(top);
    let radius = P.radius;
    let r2 = radius * radius;
    var mask = 0u;
    var occ = 0.0;
    for (var i = 0.0; i < px.n_steps; i += 1.0) {
        let q = march_point(px.center, dir_px, i, px.jit, px.step_px);
        let fq = floor(q);
        if !in_image(fq, px.size) {
            break;
        }
        let st = sample_at(px, q, fq, true);
        let use_it = st.use_it && st.dist2 > 0.0;  // not background, not the centre texel
        var corr = 0.0;  // the face plane's own cosine off the slice, as in gtao_candidate
        if SNAP {
            let t = plane_dir(px, st.ray);
            corr = low_cos - dot(t, px.view_dir) * inverseSqrt(max(dot(t, t), 1e-30));
        }
        let ln = line_of(st, r2, 0.0);
        let front2 = st.z2 < 0.0;
        let t2 = st.z + abs(st.z2);
        let seg = gtao_segment(px, st, ln, 0.0, layer1_depth(px, st, t2, radius), k, m, cos_n, top, corr, use_it);
        occ = fma(seg.w, f32(i32(countOneBits(seg.bits & ~mask))), occ);
        mask |= seg.bits;
        let seg2 = gtao_segment(px, st, ln, t2, fma(DEEP, radius, t2), k, m, cos_n, top, corr, use_it && front2);
        occ = fma(seg2.w, f32(i32(countOneBits(seg2.bits & ~mask))), occ);
        mask |= seg2.bits;
    }
    return select(0.0, full * (1.0 - occ / f32(SECTORS)), open);
}

// The bin edge nearest the arc up to the angle of the line's point at t (clamped to the
// tangent, past which the arc would fall again), in [0, SECTORS].
fn gtao_bin(px: Pixel, st: Step, ln: Line, t: f32, k: f32, m: f32, cos_n: f32, top: f32, corr: f32) -> u32 {
    let p = st.d + t * line_back(st);
    let c = clamp(dot(p, px.view_dir) * inverseSqrt(max(line_n2(ln, t), 1e-30)) + corr, -1.0, 1.0);
    let g = gtao_arc(min(acos(c), top), m, cos_n);
    return u32(i32(clamp(floor(fma(g, k, 0.5)), 0.0, f32(SECTORS))));
}

// segment_bins for gtao_sectors: the bins the line's part from t = start to end within
// R covers, and W at its point nearest the pixel's.
fn gtao_segment(px: Pixel, st: Step, ln: Line, start: f32, end: f32, k: f32, m: f32, cos_n: f32, top: f32,
                corr: f32, use_it: bool) -> Segment {
    let t0 = max(ln.tn - ln.half, start);
    let t1 = min(ln.tn + ln.half, end);
    let b0 = gtao_bin(px, st, ln, t0, k, m, cos_n, top, corr);
    let b1 = gtao_bin(px, st, ln, t1, k, m, cos_n, top, corr);
    let lo = min(b0, b1);
    let hi = max(b0, b1);
    let bits = (0xffffffffu >> (SECTORS - hi)) & (0xffffffffu << lo);
    var seg = Segment(select(0u, bits, use_it && t1 > t0 && hi > lo), 1.0);
    if ATTENUATION {
        seg.w = 1.0 - line_n2(ln, clamp(ln.tn, t0, t1)) * px.inv_r2;
    }
    return seg;
}

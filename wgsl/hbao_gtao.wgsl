// The HBAO pass (hbao.wgsl): the GTAO estimator of Jimenez et al. 2016 (ESTIMATOR = 1),
// the cosine-weighted horizon integral per slice (march_gtao, gtao_slice).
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

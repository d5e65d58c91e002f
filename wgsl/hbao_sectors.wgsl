// The HBAO pass (hbao.wgsl): the two-layer estimator (LAYERS = 2, HBAO), occluded
// elevation sectors over both depth layers (march_sectors).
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

// The direction a sample texel's line runs behind its point: its view ray, or -z in an
// orthographic view (line_of, above_plane and gtao_bin walk the same line).
fn line_back(st: Step) -> vec3<f32> {
    return select(st.ray, vec3<f32>(0.0, 0.0, -1.0), ORTHO);
}

fn line_of(st: Step, r2: f32, off: f32) -> Line {
    let back = line_back(st);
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

// How far layer 1's object under a sample reaches behind its point, as t of its view
// ray: to layer 2 where that is the object's back face (z2 > 0).  Else a guess: THIN R
// before a front face and LONE R with nothing behind (a closed object thicker than
// layer_separation would have its back face in layer 2), but never less than STEP_DEEP
// march steps at the sample's depth: a sample stands for the surface over its whole
// step, and segments thinner than the step leave that surface's bins open between
// sparse samples (params.THIN_LAYER, LONE_LAYER, STEP_LAYER; hbao.wgsl, "Two layers").
// Twin: twin/sectors.py layer1_depth.
fn layer1_depth(px: Pixel, st: Step, t2: f32, radius: f32) -> f32 {
    let step_view = px.step_px * abs(px.ray_k.x) * select(-st.z, 1.0, ORTHO);
    let guess = max(select(LONE, THIN, st.z2 < 0.0) * radius, STEP_DEEP * step_view);
    return select(guess, t2, st.z2 > 0.0);
}

// The span of a sample's line (t, as in Line) above the pixel's face plane, (lo, hi): a
// point below that plane hides nothing of the pixel's hemisphere, yet off the slice its
// elevation sine can rise above the tangent's (far behind a floor texel next to the
// pixel it nears the view ray's own sine), so a flat floor seen obliquely would darken
// (tests/gpu/test_hard_cases.py test_oblique_floor_stays_open_with_two_layers).  The
// span ends where the line meets the plane: the point whose sine plane_sine snaps to the
// tangent's, so a clipped segment ends on the tangent.  Twin: twin/sectors.py above_plane.
const FAR_T: f32 = 3.0e38;

fn above_plane(px: Pixel, st: Step) -> vec2<f32> {
    let nd = dot(px.nrm, st.d);
    let nb = dot(px.nrm, line_back(st));
    let tp = -nd / select(nb, 1.0, nb == 0.0);
    return vec2<f32>(select(select(0.0, FAR_T, nd < 0.0), tp, nb > 0.0), select(FAR_T, tp, nb < 0.0));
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
        // layer 1's object (layer1_depth); a front face behind it starts an object of
        // unknown depth, taken as DEEP R (params.UNKNOWN_DEPTH; hbao.wgsl, "Two layers").
        let front2 = st.z2 < 0.0;
        let t2 = st.z + abs(st.z2);  // layer 2's t: z1 - (its view z, stored negated or not)
        let span = above_plane(px, st);
        let seg = segment_bins(ln, max(span.x, 0.0), min(layer1_depth(px, st, t2, radius), span.y), k, use_it,
                               inv_r2);
        ao = fma(seg.w, f32(i32(countOneBits(seg.bits & ~mask))), ao);
        mask |= seg.bits;
        let seg2 = segment_bins(ln, max(span.x, t2), min(fma(DEEP, radius, t2), span.y), k, use_it && front2,
                                inv_r2);
        ao = fma(seg2.w, f32(i32(countOneBits(seg2.bits & ~mask))), ao);
        mask |= seg2.bits;
    }
    return select(0.0, ao * (1.0 - sin_h0) / f32(SECTORS), open);
}

// Gather ceiling of the HBAO pass: exactly the texture loads of wgsl/hbao.wgsl
// (main, the march loop head and sample_at) and nothing else.  Per pixel: the G-buffer
// texel (background early-out), the centre's view z, the noise texel, then for
// every direction of the same set (same angles, rotation, jitter, r_px clamp,
// n_steps and step_px) the same sample positions, the same floor() texel, and the
// same loop form as march_hbao (march.wgsl, "Loop forms": STEPS masked samples up to
// UNROLL_STEPS, else pairs with the `break` when a sample leaves the image), so that
// the ratio measures the pass's arithmetic, not a loop form the kernel lacks.  The
// view z values loaded (0 where masked) are summed and the sum written, so no load
// can be optimised away.
// Bindings (its include of the HBAO pass's declared ones) and override constants are
// those of the HBAO pass (same layouts), and
// like it the kernel runs at the AO resolution (RES_FACTOR, common.wgsl).
// Same pattern guarded by tests/integration/test_benchmarks_smoke.py
// (test_ceiling_kernel_loads_what_the_twin_marches).
#include "march.wgsl"

#include "hbao_bindings.wgsl"

// hbao.wgsl march_hbao / march_gtao loop head + sample_at, loads only: the sum of view z along one direction.
fn march_loads(center: vec2<f32>, dir_px: vec2<f32>, step_px: f32, jit: f32, n_steps: f32) -> f32 {
    var sum = 0.0;
    let size = vec2<f32>(P.width, P.height);  // as hbao.wgsl's px.size
    if STEPS <= UNROLL_STEPS {
        for (var i = 0u; i < STEPS; i++) {
            let fq = floor(march_point(center, dir_px, f32(i), jit, step_px));
            let inside = f32(i) < n_steps && in_image(fq, size);
            sum += select(0.0, load_r32(zbuf, vec2<i32>(fq)), inside);
        }
        return sum;
    }
    for (var i = 0.0; i < n_steps; i += 2.0) {
        let fa = floor(march_point(center, dir_px, i, jit, step_px));
        if !in_image(fa, size) {
            break;
        }
        let fb = floor(march_point(center, dir_px, i + 1.0, jit, step_px));
        let b_inside = i + 1.0 < n_steps && in_image(fb, size);
        let za = load_r32(zbuf, vec2<i32>(fa));
        let zb = select(0.0, load_r32(zbuf, vec2<i32>(fb)), b_inside);
        sum += za;
        sum += zb;
    }
    return sum;
}

@compute @workgroup_size(WORKGROUP_SIZE, WORKGROUP_SIZE)
fn main(
    @builtin(global_invocation_id) global_id: vec3<u32>,
    @builtin(workgroup_id) wg: vec3<u32>,
    @builtin(local_invocation_id) local: vec3<u32>,
) {
    let gid = invocation_texel(global_id, wg, local);  // the HBAO pass's tiles (march.wgsl)
    let px = vec2<i32>(gid);
    if f32(px.x) >= P.width || f32(px.y) >= P.height {
        return;
    }
    let g = textureLoad(gbuf, px * i32(RES_FACTOR), 0);  // the AO texel's source texel
    if is_background(g) {
        textureStore(ao_out, px, vec4<f32>(1.0));
        return;
    }
    let center = vec2<f32>(px) + 0.5;
    // hbao.wgsl: pos = ray_at(center) * -z with ray z = -1, so pos.z is z exactly
    let z = load_r32(zbuf, px);

    let r_px = projected_radius(z);
    if !(r_px >= 1.0) {
        textureStore(ao_out, px, vec4<f32>(1.0));
        return;
    }
    let n_steps = f32(min(STEPS, u32(r_px)));
    let step_px = r_px / n_steps;

    let rj = rotation_jitter(gid, noise_tex);
    var state = first_slice(rj.x);
    var total = 0.0;
    for (var k = 0u; k < DIRECTIONS / 2u; k++) {
        let sd = slice_direction(k, state);
        state = vec4<f32>(sd.zw, state.zw);
        total += march_loads(center, sd.xy, step_px, rj.y, n_steps);
        total += march_loads(center, -sd.xy, step_px, rj.y, n_steps);
    }
    textureStore(ao_out, px, vec4<f32>(total));
}

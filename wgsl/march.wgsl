// The per-pixel march set-up that the HBAO pass (hbao.wgsl) and the gather-ceiling
// benchmark (benchmarks/gather_ceiling.wgsl) share, so the ceiling makes exactly
// the HBAO pass's loads (tests/integration/test_benchmarks_smoke.py checks it):
// the sampling constants, the projected radius, rotation and jitter from the
// noise texel, and the slice directions.
#include "common.wgsl"
#include "tile_list.wgsl"

override DIRECTIONS: u32 = 8u;     // multiple of 4
override STEPS: u32 = 6u;          // samples per direction (at most)
override ROTATE: bool = true;      // per-pixel rotation of the direction set
override JITTER: bool = true;      // per-pixel offset of the first step
override NOISE_SIZE: u32 = 64u;    // side of the tiled noise texture

const HALF_PI: f32 = 1.5707963267948966;

// The AO radius projected to AO texels at view z (R / pixel size, whatever the
// depth, in an orthographic view).  Also clamped to the image diagonal: farther
// samples all leave the image, and with a radius beyond the image the first step
// would, ending every march (tests/gpu/test_hard_cases.py::
// test_radius_larger_than_the_image).  Below 1 (or NaN) the pixel leaves early.
fn projected_radius(z: f32) -> f32 {
    var r_proj = P.radius * P.proj_scale / -z;
    if ORTHO {
        r_proj = P.radius * P.proj_scale;
    }
    return min(min(r_proj, P.max_radius_px), length(vec2<f32>(P.width, P.height)));
}

// (rotation in [0, 1) of the direction set, first step in steps) from the pixel's
// noise texel; 0 and 1 where the effect is compiled out.
fn rotation_jitter(gid: vec2<u32>, noise_tex: texture_2d<f32>) -> vec2<f32> {
    let noise = textureLoad(noise_tex, vec2<i32>(gid % vec2<u32>(NOISE_SIZE)), 0);
    var rj = vec2<f32>(0.0, 1.0);
    if ROTATE {
        rj.x = noise.x;
    }
    if JITTER {
        rj.y = 0.1 + 0.9 * noise.y;
    }
    return rj;
}

// Loop forms.  On lavapipe a loop whose trip count differs between the SIMD lanes
// (n_steps, the break at the image edge) carries a lane mask that every loop variable
// is blended with on every iteration; a loop of the constant STEPS is unrolled by the
// shader compiler (NIR, up to about 8 samples of march_hbao's body) and has none.  So
// march_hbao, march_gtao and the gather ceiling (benchmarks/gather_ceiling.wgsl, the
// same form as the pass, so the ratio still measures the arithmetic alone) run STEPS
// samples with each masked where STEPS <= UNROLL_STEPS, and pairs of samples (both
// loads first, the second masked) with the break otherwise.  The samples are the same
// in both (a masked one's texel may be loaded, never used), in the same order
// (tests/gpu/test_march.py test_loop_forms_agree renders cases in both; the
// ceiling's loads: tests/integration/test_benchmarks_smoke.py
// test_ceiling_kernel_loads_what_the_twin_marches).  The fixed form's cost: lavapipe
// runs straight-line code under an empty lane mask too, so a SIMD group of background
// texels pays for more of it (tests/gpu/test_effects.py, the all-background frame).
// UNROLL_STEPS: params.UNROLL_STEPS, per estimator and layer count.
override UNROLL_STEPS: u32 = 8u;
// Settings.steps' upper bound: hbao.wgsl march_horizon's unrolled form holds its loads in
// an array this long, so UNROLL_STEPS may be anything up to it (an index past the end
// would be clamped: a wrong sample, no error).  tests/gpu/test_march.py
// test_unrolled_form_holds_every_step_count checks it against Settings.
const MAX_STEPS: u32 = 64u;

// Sample i of a march (the loop head the HBAO pass and the ceiling share; twin:
// _steps): q = center + dir_px * ((i + jit) * step_px) and its texel floor(q), kept
// as a float (exact for every texel of the image).  The march ends at the first
// sample whose texel lies outside the image (the image is convex and the march
// starts inside, so the samples inside are a prefix of the march).
// i is a float counting 0, 1, 2, ... (exact: at most STEPS): a u32 counter's f32(i) is an
// unsigned conversion per sample, which AVX2 (lavapipe's) lacks, for the same values.
fn march_point(center: vec2<f32>, dir_px: vec2<f32>, i: f32, jit: f32, step_px: f32) -> vec2<f32> {
    return center + dir_px * ((i + jit) * step_px);
}

// size: (P.width, P.height), read by the caller once before its loop: on lavapipe a
// uniform read after a texture load is made again per lane on every use.
fn in_image(fq: vec2<f32>, size: vec2<f32>) -> bool {
    return fq.x >= 0.0 && fq.y >= 0.0 && fq.x < size.x && fq.y < size.y;
}

// Slices: direction k and its opposite of each group of 4 orthogonal directions;
// slice 2m at angle (m + rot) * 90deg / groups, slice 2m + 1 a quarter turn on.
// The angles come from one rotation per group, not a cos/sin per slice: the state
// holds the current even-slice direction (xy) and the per-group turn (zw).
fn first_slice(rot: f32) -> vec4<f32> {
    let groups = f32(DIRECTIONS / 4u);
    return vec4<f32>(cos(HALF_PI * rot / groups), sin(HALF_PI * rot / groups),
                     cos(HALF_PI / groups), sin(HALF_PI / groups));
}

// Slice k's direction (xy) and the state for slice k + 1 (zw: the new even direction).
fn slice_direction(k: u32, state: vec4<f32>) -> vec4<f32> {
    let dir = state.xy;
    let turn = state.zw;
    if k % 2u == 1u {
        let next = vec2<f32>(dir.x * turn.x - dir.y * turn.y, dir.x * turn.y + dir.y * turn.x);
        return vec4<f32>(-dir.y, dir.x, next);
    }
    return vec4<f32>(dir, dir);
}

// `tiles`: the HBAO pass's tile list (wgsl/tile_list.wgsl, made by wgsl/tiles.wgsl in the
// same compute pass), a binding of the including shader: the HBAO pass and the gather
// ceiling share it, so the ceiling makes the loads of the same tiles.

// The invocation's texel: its tile's (TILED; past the list's end, one far off the image,
// which the caller's bounds test turns away), else the global id's.
fn invocation_texel(global_id: vec3<u32>, wg: vec3<u32>, local: vec3<u32>) -> vec2<u32> {
    if TILED {
        let unit = listed_unit(tiles.header, wg);
        if unit >= tiles.header.w {
            return vec2<u32>(OFF_LIST);
        }
        return tile_texel(tiles.list[unit], local);
    }
    return global_id.xy;
}

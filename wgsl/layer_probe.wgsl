// Settings.layers = 'auto': the probe's count over the AO texels (hbao_wgpu/gpu/passes/,
// LayerProbePass).  ao_one and ao_two are the probe march (4 directions x 4 steps, no
// noise) with one and with two layers over every STRIDE-th AO texel along each axis;
// counts[0] gets every such surface texel (view z != 0),
// counts[1] those that layer 2 darkens by more than DELTA.  The renderer reads the two
// counts back and marches two layers where counts[1] / counts[0] reaches
// params.LAYER_PROBE_SHARE (tests/gpu/test_layers.py, the test_auto_* tests).
#include "common.wgsl"

override DELTA: f32 = 0.02;  // params.LAYER_PROBE_DELTA
override STRIDE: u32 = 2u;   // params.LAYER_PROBE_STRIDE: ao_one, ao_two hold AO texel STRIDE * i at i

#include "bindings.wgsl"

@compute @workgroup_size(WORKGROUP_SIZE, WORKGROUP_SIZE)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let ip = vec2<i32>(gid.xy);
    let at = ip * i32(STRIDE);  // the AO texel probed
    if f32(at.x) >= P.width || f32(at.y) >= P.height {
        return;
    }
    if load_r32(zbuf, at) == 0.0 {
        return;  // background: no AO to change
    }
    atomicAdd(&counts[0], 1u);
    if textureLoad(ao_one, ip, 0).x - textureLoad(ao_two, ip, 0).x > DELTA {
        atomicAdd(&counts[1], 1u);
    }
}

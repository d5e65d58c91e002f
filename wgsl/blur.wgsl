// Separable blur, one axis per dispatch: a Gaussian with weights from Python
// (the 5-tap binomial kernel or one wide kernel), and with BILATERAL a
// cross-bilateral blur whose weights also fall with the view-depth difference
// to the centre: w = K(r) * exp(-(dz * sharpness)^2), sharpness already divided
// by the AO radius.  Background texels are left at 1 and never enter a
// surface's average; taps outside the image are dropped and the weights
// renormalised.  Twin: hbao_wgpu/validation/twin.py, blur_axis().
#include "common.wgsl"

override AXIS: u32 = 0u;          // 0: along x, 1: along y
override RADIUS: i32 = 2;         // half-width; taps = 2 * RADIUS + 1 (at most 63)
override BILATERAL: bool = false; // depth-aware weights

struct Kernel {
    w: array<vec4<f32>, 16>,  // w[i / 4][i % 4] = weight of offset +-i
};

@group(1) @binding(0) var<uniform> K: Kernel;
@group(1) @binding(1) var src: texture_2d<f32>;
@group(1) @binding(2) var dst: texture_storage_2d<r32float, write>;

@compute @workgroup_size(WORKGROUP_SIZE, WORKGROUP_SIZE)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let size = vec2<i32>(textureDimensions(src));
    let px = vec2<i32>(gid.xy);
    if px.x >= size.x || px.y >= size.y {
        return;
    }
    let zc = textureLoad(zbuf, px, 0).x;
    if zc == 0.0 {
        textureStore(dst, px, vec4<f32>(1.0));
        return;
    }
    let step = select(vec2<i32>(0, 1), vec2<i32>(1, 0), AXIS == 0u);
    var sum = 0.0;
    var wsum = 0.0;
    for (var i = -RADIUS; i <= RADIUS; i++) {
        let q = px + step * i;
        if any(q < vec2<i32>(0)) || any(q >= size) {
            continue;
        }
        let zq = textureLoad(zbuf, q, 0).x;
        if zq == 0.0 {
            continue;
        }
        let a = abs(i);
        var w = K.w[a / 4][a % 4];
        if BILATERAL {
            let dz = (zq - zc) * P.sharpness;
            w *= exp(-dz * dz);
        }
        sum += w * textureLoad(src, q, 0).x;
        wsum += w;
    }
    textureStore(dst, px, vec4<f32>(sum / wsum));
}

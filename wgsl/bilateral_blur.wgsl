// Cross-bilateral (depth-aware) blur, one axis per dispatch (prepended with
// common.wgsl): w = exp(-r^2 / (2 sigma^2)) * exp(-(dz * sharpness)^2), with
// dz the view-depth difference to the centre and sharpness already divided by
// the AO radius.  Background handling as in blur.wgsl.
// The NumPy twin of this file is hbao_wgpu/twin.py: bilateral_axis().

override AXIS: u32 = 0u;
override RADIUS: i32 = 4;

struct Kernel {
    w: array<vec4<f32>, 16>,  // spatial weights of offsets +-i
};

@group(0) @binding(0) var<uniform> K: Kernel;
@group(0) @binding(1) var zbuf: texture_2d<f32>;  // view z, 0 = background (linearize_depth.wgsl)
@group(0) @binding(2) var src: texture_2d<f32>;
@group(0) @binding(3) var dst: texture_storage_2d<r32float, write>;
@group(0) @binding(4) var<uniform> P: Params;

@compute @workgroup_size(8, 8)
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
        let dz = (zq - zc) * P.sharpness;
        let w = K.w[a / 4][a % 4] * exp(-dz * dz);
        sum += w * textureLoad(src, q, 0).x;
        wsum += w;
    }
    textureStore(dst, px, vec4<f32>(sum / wsum));
}

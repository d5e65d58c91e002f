// Separable Gaussian blur, one axis per dispatch (prepended with common.wgsl).
// Weights come from Python (the seed's 5-tap kernel or the single wide one).
// Background texels are left at 1 and never enter a surface's average; taps
// outside the image are dropped and the weights renormalised.
// The NumPy twin of this file is hbao_wgpu/twin.py: blur_axis().

override AXIS: u32 = 0u;    // 0: along x, 1: along y
override RADIUS: i32 = 2;   // half-width; taps = 2 * RADIUS + 1 (at most 63)

struct Kernel {
    w: array<vec4<f32>, 16>,  // w[i / 4][i % 4] = weight of offset +-i
};

@group(0) @binding(0) var<uniform> K: Kernel;
@group(0) @binding(1) var zbuf: texture_2d<f32>;  // view z, 0 = background (linearize_depth.wgsl)
@group(0) @binding(2) var src: texture_2d<f32>;
@group(0) @binding(3) var dst: texture_storage_2d<r32float, write>;

@compute @workgroup_size(8, 8)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let size = vec2<i32>(textureDimensions(src));
    let px = vec2<i32>(gid.xy);
    if px.x >= size.x || px.y >= size.y {
        return;
    }
    if textureLoad(zbuf, px, 0).x == 0.0 {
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
        if textureLoad(zbuf, q, 0).x == 0.0 {
            continue;
        }
        let a = abs(i);
        let w = K.w[a / 4][a % 4];
        sum += w * textureLoad(src, q, 0).x;
        wsum += w;
    }
    textureStore(dst, px, vec4<f32>(sum / wsum));
}

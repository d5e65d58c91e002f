// The compute passes' per-sample float texture reads (r32float, rg32float, rgba32float) as read-only storage textures: what
// `#include "reads.wgsl"` gives with Renderer(reads='storage'), the default on a CPU
// adapter.  On lavapipe a storage-texture load is code in the shader, where a
// sampled textureLoad is a call into a texel-fetch function that takes a level per
// lane (and the shader spills its live registers around the call; docs/performance.md
// has the times).  Same interface as wgsl/reads_sampled.wgsl, same bits.
alias TexR32 = texture_storage_2d<r32float, read>;
alias TexRG32 = texture_storage_2d<rg32float, read>;
alias TexRGBA32 = texture_storage_2d<rgba32float, read>;

fn load_r32(t: TexR32, p: vec2<i32>) -> f32 {
    return textureLoad(t, p).x;
}

fn load_rg32(t: TexRG32, p: vec2<i32>) -> vec2<f32> {
    return textureLoad(t, p).xy;
}

fn load_rgba32(t: TexRGBA32, p: vec2<i32>) -> vec4<f32> {
    return textureLoad(t, p);
}

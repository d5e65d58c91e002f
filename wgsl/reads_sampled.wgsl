// The compute passes' per-sample float texture reads (r32float, rg32float, rgba32float) as sampled textures (textureLoad at level 0):
// what `#include "reads.wgsl"` gives with Renderer(reads='sampled'), the default on a
// GPU.  wgsl/reads_storage.wgsl is the same interface on read-only storage textures;
// hbao_wgpu/gpu/shaders.py picks one, hbao_wgpu/gpu/passes/ (texel_reads) the
// matching bind-group layout entry.  Both read the same bits
// (tests/gpu/test_reads.py::test_sampled_and_storage_reads_give_the_same_ao).
alias TexR32 = texture_2d<f32>;
alias TexRG32 = texture_2d<f32>;  // rg32float
alias TexRGBA32 = texture_2d<f32>;  // rgba32float

fn load_r32(t: TexR32, p: vec2<i32>) -> f32 {
    return textureLoad(t, p, 0).x;
}

fn load_rg32(t: TexRG32, p: vec2<i32>) -> vec2<f32> {
    return textureLoad(t, p, 0).xy;
}

fn load_rgba32(t: TexRGBA32, p: vec2<i32>) -> vec4<f32> {
    return textureLoad(t, p, 0);
}

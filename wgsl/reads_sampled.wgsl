// The compute passes' r32float reads as sampled textures (textureLoad at level 0):
// what `#include "reads.wgsl"` gives with Renderer(reads='sampled'), the default on a
// GPU.  wgsl/reads_storage.wgsl is the same interface on read-only storage textures;
// hbao_wgpu/gpu/shaders.py picks one, hbao_wgpu/gpu/passes.py (texel_reads) the
// matching bind-group layout entry.  Both read the same bits
// (tests/gpu/test_reads.py::test_sampled_and_storage_reads_give_the_same_ao).
alias TexR32 = texture_2d<f32>;

fn load_r32(t: TexR32, p: vec2<i32>) -> f32 {
    return textureLoad(t, p, 0).x;
}

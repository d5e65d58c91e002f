// The compute passes' r32float reads as read-only storage textures: what
// `#include "reads.wgsl"` gives with Renderer(reads='storage'), the default on a CPU
// adapter.  On lavapipe a storage-texture load is code in the shader, where a
// sampled textureLoad is a call into a texel-fetch function that takes a level per
// lane (and the shader spills its live registers around the call): the HBAO pass
// takes 0.60-0.72x the time (README, "Speed").  Same interface as
// wgsl/reads_sampled.wgsl, same bits.
alias TexR32 = texture_storage_2d<r32float, read>;

fn load_r32(t: TexR32, p: vec2<i32>) -> f32 {
    return textureLoad(t, p).x;
}

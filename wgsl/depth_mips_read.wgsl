// Settings.depth_mips (DEPTH_MIPS): a march sample reads its view z from level l of the
// view-z MIP chain (wgsl/depth_mips.wgsl), l = floor(log2(offset)) - DEPTH_MIP_OFFSET
// clamped to [0, DEPTH_MIP_LEVELS], offset = the sample's larger axis offset from the
// pixel centre in AO texels (floor(log2) read exactly from the float's exponent, so the
// twin picks the same level).  Texel c of level l holds AO texel c * 2^l, so the sample
// sits at that texel: its depth belongs to the position used, as at level 0.  With
// DEPTH_MIPS off the level is 0 and the load is the plain view-z load.
// Twin: hbao_wgpu/validation/twin/depth.py, sample_texel() and depth_mips().
#include "depth_mips_atlas.wgsl"

override DEPTH_MIPS: bool = false;  // zmips (the including pass's binding): the chain, every level (an atlas)

// (texel xy, level) of a sample at offset `off` from the pixel centre in texel fq.
fn sample_texel(off: vec2<f32>, fq: vec2<f32>) -> vec3<f32> {
    if !DEPTH_MIPS {
        return vec3<f32>(fq, 0.0);
    }
    let a = max(abs(off.x), abs(off.y));
    let e = i32((bitcast<u32>(a) >> 23u) & 0xffu) - 127;  // floor(log2(a)) for a normal a > 0
    let l = u32(clamp(e - DEPTH_MIP_OFFSET, 0, DEPTH_MIP_LEVELS));
    return vec3<f32>(vec2<f32>((vec2<u32>(fq) >> vec2<u32>(l)) << vec2<u32>(l)), f32(l));
}

fn load_depth(fq: vec2<f32>, l: u32) -> f32 {
    if DEPTH_MIPS {
        let at = mip_texel(vec2<u32>(fq) >> vec2<u32>(l), l, mip_size0(textureDimensions(zmips)));
        return textureLoad(zmips, vec2<i32>(at), 0).x;
    }
    return load_r32(zbuf, vec2<i32>(fq));
}

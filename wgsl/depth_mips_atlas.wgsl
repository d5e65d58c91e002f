// Where each level of the view-z MIP chain lies in its one-level texture (an atlas,
// resources.DepthMips): level 0, padded to a multiple of 2^DEPTH_MIP_LEVELS, at the
// origin; level l >= 1 in a column beside it, each below the one before.  The atlas
// is (3/2 W0, H0) for level 0 of W0 x H0.  One level, no MIP levels: wgpu's OpenGL
// backend reads the coarser MIP levels of a texture wrongly in the HBAO pass.

// The size of level 0 from the atlas' size.
fn mip_size0(atlas: vec2<u32>) -> vec2<u32> {
    return vec2<u32>(atlas.x / 3u * 2u, atlas.y);
}

// The atlas texel of level l's texel c.
fn mip_texel(c: vec2<u32>, l: u32, size0: vec2<u32>) -> vec2<u32> {
    if l == 0u {
        return c;
    }
    return c + vec2<u32>(size0.x, size0.y - (size0.y >> (l - 1u)));
}

// hbao_wgpu.integrations.pygfx, HBAOPass: the colour times the AO, alpha kept.  A
// fragment shader in pygfx's effect-pass form: pygfx's FullQuadPass prepends the
// full-screen quad (Varyings) and the bindings colorTex and aoTex (the AO in .r, an
// rgba16float texture Renderer.encode_ao wrote), both the size of the target.  The
// multiply happens in linear colour: pygfx's colour textures are sRGB-encoded and
// decode on load.
@fragment
fn fs_main(varyings: Varyings) -> @location(0) vec4<f32> {
    let texIndex = vec2i(varyings.position.xy);
    let color = textureLoad(colorTex, texIndex, 0);
    let ao = textureLoad(aoTex, texIndex, 0).r;
    return vec4<f32>(color.rgb * ao, color.a);
}

// The HBAO pass's and the blur's tile list (wgsl/tile_list.wgsl; HbaoPass): the tiles
// holding an AO texel with a view z, listed for both (the blur's own test; the HBAO pass
// marches the texels whose source texel is not background, and every G-buffer source
// writes view z 0 exactly there: the G-buffer pass clears both, linearize_depth.wgsl
// and normals.wgsl write one from the other).  A tile left out gets AO 1 in the HBAO
// output and in both blur textures, what the HBAO pass and every blur dispatch write at
// a background texel.  One invocation per tile, looping over its texels: a workgroup per
// tile with a shared flag and a barrier cost lavapipe as much as the HBAO pass's own
// background workgroups.
#include "common.wgsl"
#include "tile_list.wgsl"
#include "tile_append.wgsl"

#include "bindings.wgsl"

@compute @workgroup_size(WORKGROUP_SIZE, WORKGROUP_SIZE)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    // the AO texels: P.width, P.height may be fractional below full resolution (the HBAO
    // pass marches texel i where i < P.width, i.e. i < ceil(P.width), the texture's size)
    let size = textureDimensions(ao_out);
    let first = gid.xy * TILE;
    if first.x >= size.x || first.y >= size.y {
        return;
    }
    if holds_surface(zbuf, first, TILE, size) {
        append_tile(gid.xy, 1u);
        // the blur's list, as append_tile does for `tiles`
        let slot = atomicAdd(&blur_tiles.count, 1u);
        blur_tiles.list[slot] = tile_code(gid.xy);
        atomicMax(&blur_tiles.columns, slot / BLUR_TILES_PER_GROUP / blur_tiles.rows + 1u);
        return;
    }
    for (var j = 0u; j < TILE * TILE; j++) {
        let q = first + vec2<u32>(j % TILE, j / TILE);
        if all(q < size) {
            textureStore(ao_out, vec2<i32>(q), vec4<f32>(1.0));
            textureStore(blur_a, vec2<i32>(q), vec4<f32>(1.0));
            textureStore(blur_b, vec2<i32>(q), vec4<f32>(1.0));
        }
    }
}

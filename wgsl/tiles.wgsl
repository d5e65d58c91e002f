// The HBAO pass's tile list (wgsl/tile_list.wgsl; HbaoPass): the tiles holding an AO
// texel the pass marches, by the pass's own test (is_background of the AO texel's source
// texel, at AO texels inside the image); a tile of background alone gets AO 1 here, what
// the pass writes at a background texel.
// One invocation per tile, looping over its texels: a workgroup per tile with a shared
// flag and a barrier cost lavapipe as much as the HBAO pass's own background workgroups.
#include "common.wgsl"
#include "tile_list.wgsl"
#include "tile_append.wgsl"

@group(1) @binding(0) var gbuf: TexRGBA32;
@group(1) @binding(1) var ao_out: texture_storage_2d<r32float, write>;
@group(1) @binding(2) var<storage, read_write> tiles: Tiles;

@compute @workgroup_size(WORKGROUP_SIZE, WORKGROUP_SIZE)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    // the AO texels: P.width, P.height may be fractional below full resolution (the HBAO
    // pass marches texel i where i < P.width, i.e. i < ceil(P.width), the texture's size)
    let size = textureDimensions(ao_out);
    let first = gid.xy * TILE;
    if first.x >= size.x || first.y >= size.y {
        return;
    }
    var marched = false;
    for (var j = 0u; j < TILE * TILE; j++) {
        let q = first + vec2<u32>(j % TILE, j / TILE);
        if all(q < size) {
            marched = marched || !is_background(load_rgba32(gbuf, vec2<i32>(q * RES_FACTOR)));
        }
    }
    if marched {
        append_tile(gid.xy, 1u);
        return;
    }
    for (var j = 0u; j < TILE * TILE; j++) {
        let q = first + vec2<u32>(j % TILE, j / TILE);
        if all(q < size) {
            textureStore(ao_out, vec2<i32>(q), vec4<f32>(1.0));
        }
    }
}

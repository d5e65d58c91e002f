// The blur's tile list (wgsl/tile_list.wgsl; BlurPass): the tiles of AO texels with a
// texel the blur averages, by its own test (view z != 0, at texels inside the image); a
// tile left out gets AO 1 in both blur textures, what every blur dispatch writes at a
// background texel, so whichever of them a dispatch writes holds it.  The blur runs
// BLUR_TILES_PER_GROUP listed tiles per workgroup (wgsl/blur.wgsl).  One invocation per
// tile, as wgsl/tiles.wgsl.
#include "common.wgsl"
#include "tile_list.wgsl"
#include "tile_append.wgsl"

@group(1) @binding(0) var ao_a: texture_storage_2d<r32float, write>;
@group(1) @binding(1) var ao_b: texture_storage_2d<r32float, write>;
@group(1) @binding(2) var<storage, read_write> tiles: Tiles;

@compute @workgroup_size(WORKGROUP_SIZE, WORKGROUP_SIZE)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let size = textureDimensions(ao_a);
    let first = gid.xy * TILE;
    if first.x >= size.x || first.y >= size.y {
        return;
    }
    var averaged = false;
    for (var j = 0u; j < TILE * TILE; j++) {
        let q = first + vec2<u32>(j % TILE, j / TILE);
        if all(q < size) {
            averaged = averaged || load_r32(zbuf, vec2<i32>(q)) != 0.0;
        }
    }
    if averaged {
        append_tile(gid.xy, BLUR_TILES_PER_GROUP);
        return;
    }
    for (var j = 0u; j < TILE * TILE; j++) {
        let q = first + vec2<u32>(j % TILE, j / TILE);
        if all(q < size) {
            textureStore(ao_a, vec2<i32>(q), vec4<f32>(1.0));
            textureStore(ao_b, vec2<i32>(q), vec4<f32>(1.0));
        }
    }
}

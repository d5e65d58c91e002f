// The upsample's tile list (wgsl/tile_list.wgsl; UpsamplePass): the tiles of AO texels
// (blocks of RES_FACTOR x RES_FACTOR full-resolution pixels, the upsample's invocations)
// whose blocks hold a pixel the upsample weighs, by its own test (view z != 0 at a pixel
// inside the image); the pixels of a tile left out get AO 1 here, what the upsample
// writes at a background pixel.  One invocation per tile, as wgsl/tiles.wgsl.
#include "common.wgsl"
#include "tile_list.wgsl"
#include "tile_append.wgsl"

#include "bindings.wgsl"

@compute @workgroup_size(WORKGROUP_SIZE, WORKGROUP_SIZE)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let size = textureDimensions(ao_out);
    let side = TILE * RES_FACTOR;  // a tile's side in full-resolution pixels
    let first = gid.xy * side;
    if first.x >= size.x || first.y >= size.y {
        return;
    }
    if holds_surface(z_full, first, side, size) {
        append_tile(gid.xy, 1u);
        return;
    }
    for (var j = 0u; j < side * side; j++) {
        let q = first + vec2<u32>(j % side, j / side);
        if all(q < size) {
            textureStore(ao_out, vec2<i32>(q), vec4<f32>(1.0));
        }
    }
}

// The HBAO pass's tile list (HbaoPass, hbao_wgpu/gpu/passes.py): the tiles of
// WORKGROUP_SIZE x WORKGROUP_SIZE AO texels, the HBAO pass's own workgroups, that hold
// a surface texel (the HBAO pass's own test: is_background of the AO texel's source
// texel), appended to a list the HBAO pass then dispatches over
// (dispatch_workgroups_indirect, one workgroup per listed tile); a tile of background
// alone gets AO 1 here, what the HBAO pass writes at a background texel.
// One invocation per tile, looping over its texels: a workgroup per tile, with a
// workgroup flag and a barrier, cost as much on lavapipe as the HBAO pass's own
// background workgroups (benchmarks/tiles_ab.py).
// Why a list: lavapipe runs a workgroup's code under a lane mask whatever the mask
// holds, so a workgroup of background texels costs about a third of a full one
// (tests/gpu/test_effects.py, the all-background frame); a tile left out costs nothing.
// The AO is the same bit for bit with and without the list (tests/gpu/test_tiles.py).
#include "common.wgsl"

@group(1) @binding(0) var gbuf: TexRGBA32;
@group(1) @binding(1) var ao_out: texture_storage_2d<r32float, write>;
@group(1) @binding(2) var<storage, read_write> tiles: Tiles;

// The indirect dispatch's arguments, then the list.  The copy before this dispatch sets
// groups = 0, y = z = 1 (resources.py tile_header).
struct Tiles {
    groups: atomic<u32>,  // tiles listed: the dispatch's workgroup count in x
    y: u32,
    z: u32,
    pad: u32,
    list: array<u32>,     // tile (x, y) as x | y << 16
};

const TILE: u32 = WORKGROUP_SIZE;

@compute @workgroup_size(WORKGROUP_SIZE, WORKGROUP_SIZE)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    // the AO texels: P.width, P.height may be fractional below full resolution (the HBAO
    // pass marches texel i where i < P.width, i.e. i < ceil(P.width), the texture's size)
    let size = textureDimensions(ao_out);
    let first = gid.xy * TILE;
    if first.x >= size.x || first.y >= size.y {
        return;
    }
    var surface = false;
    for (var j = 0u; j < TILE * TILE; j++) {
        let q = first + vec2<u32>(j % TILE, j / TILE);
        if all(q < size) {
            surface = surface || !is_background(load_rgba32(gbuf, vec2<i32>(q * RES_FACTOR)));
        }
    }
    if surface {
        tiles.list[atomicAdd(&tiles.groups, 1u)] = gid.x | (gid.y << 16u);
        return;
    }
    for (var j = 0u; j < TILE * TILE; j++) {
        let q = first + vec2<u32>(j % TILE, j / TILE);
        if all(q < size) {
            textureStore(ao_out, vec2<i32>(q), vec4<f32>(1.0));
        }
    }
}

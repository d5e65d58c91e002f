// Tile lists (hbao_wgpu/gpu/passes.py TilesPass): the tiles of WORKGROUP_SIZE x
// WORKGROUP_SIZE AO texels a pass runs over, one workgroup per listed tile
// (dispatch_workgroups_indirect), the others left out because they need no work; the
// list step (wgsl/tiles.wgsl, wgsl/tiles_upsample.wgsl) writes what the pass would have
// written there.  Why: lavapipe runs a workgroup's code under its lane mask whatever the
// mask holds, so a workgroup of background texels costs about a third of a full one in
// the HBAO pass and as much as a full one in the upsample; a tile left out costs nothing.
// The AO is the same bit for bit with and without the lists (tests/gpu/test_tiles.py).

// TILED: the pass runs over its list (Renderer.tiles, on by default); else over the image.
override TILED: bool = false;

// A list as its pass reads it: the indirect dispatch's arguments, then the tiles.
struct TileList {
    header: vec4<u32>,  // workgroups x, y = 1, z = 1, unused
    list: array<u32>,   // tile (x, y) as x | y << 16
};

// The same buffer as the list step writes it (the copy before that step sets groups = 0,
// y = z = 1: resources.py tile_header).
struct Tiles {
    groups: atomic<u32>,  // tiles listed: the dispatch's workgroup count in x
    y: u32,
    z: u32,
    pad: u32,
    list: array<u32>,
};

const TILE: u32 = WORKGROUP_SIZE;

// Tile (x, y) as the list holds it.
fn tile_code(tile: vec2<u32>) -> u32 {
    return tile.x | (tile.y << 16u);
}

// The texel of invocation `local` of the workgroup running listed tile `code`.
fn tile_texel(code: u32, local: vec3<u32>) -> vec2<u32> {
    return vec2<u32>(code & 0xffffu, code >> 16u) * TILE + local.xy;
}

// The blur runs BLUR_BLOCK texels per invocation, so a workgroup's invocations cover
// BLUR_BLOCK tiles (a tile is TILE * TILE / BLUR_BLOCK invocations; TILE = WORKGROUP_SIZE).
const BLUR_TILES_PER_GROUP: u32 = u32(BLUR_BLOCK);

// A list whose pass runs several tiles per workgroup (the blur): the tiles are counted
// apart from the workgroups (one per BLUR_TILES_PER_GROUP tiles begun).
struct CountedTiles {
    groups: atomic<u32>,
    y: u32,
    z: u32,
    count: atomic<u32>,  // tiles listed
    list: array<u32>,
};

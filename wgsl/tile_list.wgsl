// Tile lists (hbao_wgpu/gpu/passes/ TilesPass): the tiles of WORKGROUP_SIZE x
// WORKGROUP_SIZE AO texels a pass runs over, dispatched indirectly, the others left out
// because they need no work.  The HBAO pass and the upsample each run a list step first
// (wgsl/tiles.wgsl, which lists for the blur too; tiles_upsample.wgsl; both with
// tile_append.wgsl), which lists the tiles by the passes' own test and writes what the
// passes would have written at the others (AO 1).  Why: lavapipe runs a workgroup's code
// under its lane mask whatever the mask holds, so a workgroup of background texels costs
// the passes much of a full one, and a tile left out costs nothing (docs/performance.md,
// benchmarks/tiles_ab.py; on a GPU the lists are off: Renderer(forms=...)).  The AO is the same
// bit for bit with and without the lists (tests/gpu/test_tiles.py).

// TILED: the pass runs over its list (Renderer.tiles, on by default); else over the image.
override TILED: bool = false;

// The list's workgroups: an indirect dispatch of (columns, rows, 1) workgroups, rows set
// before the list step (resources.py tile_header: enough that the columns stay within
// the device's workgroups per dimension), columns grown by the step as it lists; the
// workgroup at (x, y) runs unit x * rows + y, a unit being a tile (the blur's:
// BLUR_TILES_PER_GROUP tiles), and a workgroup past the count does nothing.

// A list as its pass reads it.
struct TileList {
    header: vec4<u32>,  // columns, rows, 1, tiles listed
    list: array<u32>,   // tile (x, y) as x | y << 16
};

// The same buffer as the list step writes it.
struct Tiles {
    columns: atomic<u32>,
    rows: u32,
    z: u32,
    count: atomic<u32>,
    list: array<u32>,
};

const TILE: u32 = WORKGROUP_SIZE;

// The blur runs BLUR_BLOCK texels per invocation, so a workgroup's invocations cover
// BLUR_BLOCK tiles (a tile is TILE * TILE / BLUR_BLOCK invocations; TILE = WORKGROUP_SIZE).
const BLUR_TILES_PER_GROUP: u32 = u32(BLUR_BLOCK);

// Tile (x, y) as the list holds it.
fn tile_code(tile: vec2<u32>) -> u32 {
    return tile.x | (tile.y << 16u);
}

// The unit workgroup `wg` runs (see above).
fn listed_unit(header: vec4<u32>, wg: vec3<u32>) -> u32 {
    return wg.x * header.y + wg.y;
}

// A texel coordinate no image has (2^30: positive as an i32, beyond any texture side),
// for a workgroup past a list's end.
const OFF_LIST: u32 = 0x40000000u;

// The texel of invocation `local` of the workgroup running listed tile `code`.
fn tile_texel(code: u32, local: vec3<u32>) -> vec2<u32> {
    return vec2<u32>(code & 0xffffu, code >> 16u) * TILE + local.xy;
}

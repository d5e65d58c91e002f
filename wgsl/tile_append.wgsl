// The list steps' append (wgsl/tile_list.wgsl): each step declares its list as
// `tiles: Tiles` (read_write) and includes this after tile_list.wgsl.

// List tile `tile`, for a pass that runs `per_group` tiles per workgroup: the columns
// grow to cover the unit it falls in (tile_list.wgsl, "The list's workgroups").
fn append_tile(tile: vec2<u32>, per_group: u32) {
    let slot = atomicAdd(&tiles.count, 1u);
    tiles.list[slot] = tile_code(tile);
    atomicMax(&tiles.columns, slot / per_group / tiles.rows + 1u);
}

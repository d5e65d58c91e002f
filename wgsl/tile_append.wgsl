// What the list steps (wgsl/tile_list.wgsl) share: the append and the surface test.
// Each step declares its list as `tiles: Tiles` (read_write) and includes this after
// common.wgsl and tile_list.wgsl.

// List tile `tile`, for a pass that runs `per_group` tiles per workgroup: the columns
// grow to cover the unit it falls in (tile_list.wgsl, "The list's workgroups").
fn append_tile(tile: vec2<u32>, per_group: u32) {
    let slot = atomicAdd(&tiles.count, 1u);
    tiles.list[slot] = tile_code(tile);
    atomicMax(&tiles.columns, slot / per_group / tiles.rows + 1u);
}

// Whether the side x side block of `z` from texel `first` holds a view z other than 0
// (a surface) at a texel inside `size`: the list steps' test (wgsl/tiles.wgsl over AO
// texels, wgsl/tiles_upsample.wgsl over full-resolution pixels).
fn holds_surface(z: TexR32, first: vec2<u32>, side: u32, size: vec2<u32>) -> bool {
    var found = false;
    for (var j = 0u; j < side * side; j++) {
        let q = first + vec2<u32>(j % side, j / side);
        if all(q < size) {
            found = found || load_r32(z, vec2<i32>(q)) != 0.0;
        }
    }
    return found;
}

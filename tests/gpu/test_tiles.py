"""Tile lists (wgsl/tile_list.wgsl, Renderer.tiles): the HBAO pass marches only the
tiles of AO texels that hold a surface texel, the blur averages only the tiles with a
view z, the upsample weighs only the tiles whose blocks hold a surface pixel, and the
tiles left out get AO 1.  The AO is the same bit for
bit as over the whole image, on a frame after one that covered every tile (so a tile
left out cannot keep the last frame's AO), and each list holds exactly its tiles."""

from __future__ import annotations

import contextlib

import numpy as np
import pytest
import trimesh

import hbao_wgpu as hb
from hbao_wgpu.params import BLUR_BLOCK, WORKGROUP_SIZE


@contextlib.contextmanager
def tiles(renderer, on: bool):
    was = renderer.tiles
    renderer.tiles = on
    try:
        yield
    finally:
        renderer.tiles = was


def sparse_scene(w: int, h: int):
    """A sphere on a slab, off centre in an empty frame: part of the image covered (with
    AO where they meet), the rest background, tiles of both kinds and mixed ones along
    the outline."""
    cam = hb.Camera(eye=(1.2, 1.0, 4.0), target=(0, -0.5, 0), fov_y_deg=50, near=0.1, far=20, width=w, height=h)
    slab = trimesh.creation.box(extents=(1.4, 0.2, 1.4)).apply_translation((0, -1.1, 0))
    return [trimesh.creation.icosphere(subdivisions=3), slab], cam


def full_scene(w: int, h: int):
    return hb.demo_scene(), hb.demo_camera(w, h)


SETTINGS = {
    "defaults": hb.Settings(),
    "full": hb.Settings(resolution="full"),
    "quarter gtao": hb.Settings(resolution="quarter", estimator="gtao"),
    "two layers": hb.Settings(resolution="half", layers=2),
    "depth mips": hb.Settings(resolution="full", depth_mips=True),
    "bilateral blur": hb.Settings(resolution="half", blur="bilateral", blur_passes=3),
}


@pytest.mark.parametrize("name", list(SETTINGS))
def test_tiles_give_the_same_ao_bit_for_bit(renderer, name):
    # 150 x 94: neither 8 nor 8 x 2 nor 8 x 4 divides it, so the last tiles of each row
    # and column are partly outside the AO image (and at quarter resolution its height
    # is fractional in the constants: P.height = 23.5 for 24 texels)
    s = SETTINGS[name]
    w, h = 150, 94
    got = {}
    for on in (False, True):
        with tiles(renderer, on):
            for make in (full_scene, sparse_scene, full_scene, sparse_scene):
                mesh, cam = make(w, h)
                got[on, make.__name__] = renderer.render(mesh, cam, s, intermediates=True)
    for scene in ("full_scene", "sparse_scene"):
        a, b = got[False, scene], got[True, scene]
        assert "hbao_tiles" in b.passes and "hbao_tiles" not in a.passes
        np.testing.assert_array_equal(b.raw_ao, a.raw_ao, err_msg=f"{name}, {scene}: raw AO")
        np.testing.assert_array_equal(b.ao, a.ao, err_msg=f"{name}, {scene}: AO")
    sparse = got[True, "sparse_scene"]
    covered = (np.sum(sparse.gbuffer[..., :3] ** 2, -1) >= 0.25).mean()
    assert 0.05 < covered < 0.5 and np.any(sparse.raw_ao < 0.99), "the sparse scene: background, surface, and AO"


def _tile_list(renderer, w: int, h: int, factor: int, which: str = "tiles") -> set:
    """The tiles list `which` holds after the last render at this size, its header checked
    (wgsl/tile_list.wgsl: columns x rows workgroups, each running one unit: a tile, or the
    blur's BLUR_BLOCK tiles; the columns within the device's limit)."""
    t = renderer.resources.targets_for(w, h, factor)
    raw = np.frombuffer(renderer.device.queue.read_buffer(getattr(t, which)), np.uint32)
    columns, rows, z, count = (int(v) for v in raw[:4])
    per = BLUR_BLOCK if which == "blur_tiles" else 1
    assert z == 1 and rows >= 1 and columns <= renderer.resources.max_groups
    units = -(-count // per)
    assert columns == -(-units // rows), "as many columns as the units listed need"
    listed = [(int(v & 0xFFFF), int(v >> 16)) for v in raw[4 : 4 + count]]
    assert len(set(listed)) == len(listed), "a tile listed twice would be marched twice"
    return set(listed)


@pytest.mark.parametrize("resolution, factor", [("full", 1), ("half", 2), ("quarter", 4)])
def test_tile_list_holds_exactly_the_tiles_with_a_surface_texel(renderer, resolution, factor):
    w, h = 150, 94
    mesh, cam = sparse_scene(w, h)
    res = renderer.render(mesh, cam, hb.Settings(resolution=resolution), intermediates=True)
    # the HBAO pass's own test, at each AO texel's source texel (hbao.wgsl main)
    src = res.gbuffer[::factor, ::factor, :3]
    surface = np.sum(src * src, -1) >= 0.25
    assert surface.shape == res.raw_ao.shape
    n = WORKGROUP_SIZE
    want = _tiles_of(surface, n)
    assert 0 < len(want) < len(_tiles_of(np.ones_like(surface), n)), "the scene must have tiles of both kinds"
    assert _tile_list(renderer, w, h, factor) == want
    # the blur's list is made with it (wgsl/tiles.wgsl: view z != 0, which every G-buffer
    # source writes exactly where the source texel is not background)
    assert _tile_list(renderer, w, h, factor, "blur_tiles") == want
    # a tile left out is background throughout, and has AO 1
    out = np.ones_like(surface)
    for tx, ty in want:
        out[ty * n : (ty + 1) * n, tx * n : (tx + 1) * n] = False
    assert np.all(res.raw_ao[out] == 1.0)


def test_an_empty_frame_lists_no_tile(renderer):
    mesh, cam = sparse_scene(64, 48)
    res = renderer.render(hb.demo_scene(), hb.demo_camera(64, 48), hb.Settings(resolution="full"))
    assert np.any(res.ao < 1)  # the frame before covered the image
    cam_away = hb.Camera(eye=(0, 0, 3.2), target=(0, 0, 10), fov_y_deg=50, near=0.1, far=20, width=64, height=48)
    res = renderer.render(mesh, cam_away, hb.Settings(resolution="full"), intermediates=True)
    assert _tile_list(renderer, 64, 48, 1) == set()
    assert np.all(res.raw_ao == 1.0) and np.all(res.ao == 1.0)


def _tiles_of(mask: np.ndarray, side: int) -> set:
    """The (x, y) tiles of side x side texels of `mask` that hold a True texel."""
    ny, nx = -(-mask.shape[0] // side), -(-mask.shape[1] // side)
    return {
        (x, y) for y in range(ny) for x in range(nx) if mask[y * side : (y + 1) * side, x * side : (x + 1) * side].any()
    }


@pytest.mark.parametrize("resolution, factor", [("half", 2), ("quarter", 4)])
def test_upsample_list_holds_the_tiles_whose_blocks_hold_a_surface_pixel(renderer, resolution, factor):
    # 150 x 94 at quarter resolution: the last block row and column are partly outside the image
    w, h = 150, 94
    mesh, cam = sparse_scene(w, h)
    res = renderer.render(mesh, cam, hb.Settings(resolution=resolution), intermediates=True)
    # the upsample weighs the pixels with a view z, which the G-buffer pass writes where
    # it writes a normal: the surface pixels at full resolution
    surface = np.sum(res.gbuffer[..., :3] ** 2, -1) >= 0.25
    want = _tiles_of(surface, WORKGROUP_SIZE * factor)
    # blocks of surface pixels whose own AO texel is background (the outline) make this
    # list hold tiles the HBAO pass's may not; both are checked against their own tests
    hbao_want = _tiles_of(surface[::factor, ::factor], WORKGROUP_SIZE)
    assert hbao_want <= want and 0 < len(want) < len(_tiles_of(np.ones_like(surface), WORKGROUP_SIZE * factor))
    assert _tile_list(renderer, w, h, factor, "upsample_tiles") == want
    assert _tile_list(renderer, w, h, factor) == hbao_want
    out = np.ones_like(surface)
    n = WORKGROUP_SIZE * factor
    for tx, ty in want:
        out[ty * n : (ty + 1) * n, tx * n : (tx + 1) * n] = False
    assert out.any() and np.all(res.ao[out] == 1.0)


@pytest.mark.parametrize("name", ["defaults", "quarter gtao", "bilateral blur"])
def test_lists_of_several_rows_give_the_same_ao(renderer, name):
    """A list's dispatch is (columns, rows, 1) workgroups, the rows set so that the columns
    stay within the device's workgroups per dimension (65535: 4096 x 2160 at full
    resolution lists up to 138 240 tiles).  The limit lowered to 3 makes lists of several
    rows on a small image (also past the list's end: the last column's extra workgroups),
    and the AO stays the same bit for bit."""
    s = SETTINGS[name]
    w, h = 150, 94
    got = {}
    limit = renderer.resources.max_groups
    try:
        for on, groups in ((False, limit), (True, 3)):
            renderer.resources.max_groups = groups
            with tiles(renderer, on):
                mesh, cam = full_scene(w, h)
                renderer.render(mesh, cam, s)
                mesh, cam = sparse_scene(w, h)
                got[on] = renderer.render(mesh, cam, s, intermediates=True)
        factor = {"full": 1, "half": 2, "quarter": 4}[got[True].resolution]
        rows = [
            int(
                np.frombuffer(
                    renderer.device.queue.read_buffer(getattr(renderer.resources.targets_for(w, h, factor), k), 0, 8),
                    np.uint32,
                )[1]
            )
            for k in ("tiles", "blur_tiles")
        ]
        assert min(rows) > 1, rows
        for k in ("tiles", "blur_tiles"):
            _tile_list(renderer, w, h, factor, k)  # the header's columns within the lowered limit
    finally:
        renderer.resources.max_groups = limit
    np.testing.assert_array_equal(got[True].raw_ao, got[False].raw_ao)
    np.testing.assert_array_equal(got[True].ao, got[False].ao)


@pytest.mark.parametrize("normals_given", [True, False], ids=["normals and depth", "depth alone"])
def test_lists_of_a_gbuffer_from_elsewhere(renderer, normals_given):
    """The HBAO pass's list is made from view z (wgsl/tiles.wgsl), the pass's own test is
    the source texel's normal: a G-buffer from elsewhere goes through depth linearisation
    (view z 0 exactly where the normal marks background) or, from depth alone, through
    the normals pass (a normal exactly where view z is not 0), so both agree; the AO
    over the lists is the one over the whole image, the list the normals' tiles."""
    w, h = 150, 94
    mesh, cam = sparse_scene(w, h)
    s = hb.Settings(resolution="half")
    src = renderer.render(mesh, cam, s, intermediates=True).gbuffer
    normals, depth = (src[..., :3] if normals_given else None), src[..., 3].copy()
    if not normals_given:
        depth[np.sum(src[..., :3] ** 2, -1) < 0.25] = np.nan  # depth alone: background is not finite
    got = {}
    for on in (False, True):
        with tiles(renderer, on):
            renderer.render(*full_scene(w, h), s)  # a full frame first, at the same size
            got[on] = renderer.render_gbuffer_input(normals, depth, cam, s, intermediates=True)
    np.testing.assert_array_equal(got[True].raw_ao, got[False].raw_ao)
    np.testing.assert_array_equal(got[True].ao, got[False].ao)
    g = got[True].gbuffer[::2, ::2, :3]
    assert _tile_list(renderer, w, h, 2) == _tiles_of(np.sum(g * g, -1) >= 0.25, WORKGROUP_SIZE)

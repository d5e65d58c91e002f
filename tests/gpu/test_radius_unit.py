"""A radius relative to the scene (Settings.radius_unit = 'scene'): resolved to view
units from the bounding radius of what is drawn, reported in AOResult.radius, and so
the same picture whatever the mesh's units."""

from __future__ import annotations

import numpy as np
import pytest

import hbao_wgpu as hb

from helpers import demo, scaled_view


def test_scene_radius_is_the_fraction_of_the_bounding_radius(renderer):
    mesh, cam = demo(40)
    lo, hi = mesh.bounds
    r_scene = float(np.linalg.norm(hi - lo) / 2)
    rel = renderer.render(mesh, cam, hb.Settings(radius=0.15, radius_unit="scene"))
    ab = renderer.render(mesh, cam, hb.Settings(radius=0.15 * r_scene))
    assert rel.radius == pytest.approx(0.15 * r_scene, rel=1e-12) and ab.radius == rel.radius
    np.testing.assert_array_equal(rel.ao, ab.ao)


@pytest.mark.parametrize("k", [1e-3, 25.4, 1e4], ids=["metres_to_km", "inches_to_mm", "to_1e4"])
def test_scene_radius_gives_the_same_picture_in_any_units(renderer, k):
    mesh, cam = demo(40)
    s = hb.Settings(radius=0.15, radius_unit="scene")
    ref = renderer.render(mesh, cam, s)
    got = renderer.render(*scaled_view(mesh, cam, k), s)
    assert got.radius == pytest.approx(ref.radius * k, rel=1e-9)
    # float32 rounding of positions at another scale flips a sample now and then
    # (tests/gpu/test_hard_cases.py SCALE_* bounds, with their reason)
    d = np.abs(got.ao.astype(np.float64) - ref.ao)
    assert d.mean() < 1e-4 and d.max() < 0.1, (d.mean(), d.max())


def test_scene_radius_of_an_own_gbuffer_uses_the_visible_points(renderer):
    mesh, cam = demo(40)
    g = renderer.render(mesh, cam, intermediates=True).gbuffer
    res = renderer.render_gbuffer_input(g[..., :3], g[..., 3], cam, hb.Settings(radius=0.2, radius_unit="scene"))
    lo, hi = mesh.bounds
    # the visible points' box in view space: smaller than the mesh where backs are
    # hidden, up to sqrt(3) larger where the view axes are rotated against the world's
    world = 0.2 * np.linalg.norm(hi - lo) / 2
    assert 0.3 * world < res.radius <= 3**0.5 * world, (res.radius, world)


def test_a_scene_radius_beyond_the_accepted_range_is_an_error(renderer):
    mesh, cam = demo(16)
    with pytest.raises(ValueError, match="scene's bounding radius"):
        renderer.render(mesh, cam, hb.Settings(radius=1e12, radius_unit="scene"))

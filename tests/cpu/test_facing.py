"""hbao_wgpu/facing.py: which vertices' triangles the peel may trust the facing of
(closed, consistently wound components: +1 outward, -1 inward; 0 elsewhere)."""

from __future__ import annotations

import numpy as np
import trimesh

from hbao_wgpu.facing import vertex_orientation


def _orient(m):
    return vertex_orientation(m.vertices, m.faces)


def test_closed_boxes_outward_and_inward():
    box = trimesh.creation.box()
    np.testing.assert_array_equal(_orient(box), 1)
    box.invert()
    np.testing.assert_array_equal(_orient(box), -1)


def test_open_or_inconsistent_surfaces_are_unknown():
    quad = trimesh.Trimesh([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], [[0, 1, 2], [0, 2, 3]])
    np.testing.assert_array_equal(_orient(quad), 0)
    box = trimesh.creation.box()
    f = box.faces.copy()
    f[3] = f[3][::-1]  # one triangle wound the other way
    np.testing.assert_array_equal(vertex_orientation(box.vertices, f), 0)
    open_box = trimesh.Trimesh(box.vertices, box.faces[2:], process=False)  # two triangles missing
    np.testing.assert_array_equal(_orient(open_box), 0)


def test_each_component_on_its_own_and_unshared_corners_merged():
    box, sphere = trimesh.creation.box(), trimesh.creation.icosphere(1)
    quad = trimesh.Trimesh([[0, 0, 3], [1, 0, 3], [1, 1, 3]], [[0, 1, 2]])
    m = trimesh.util.concatenate([box, quad, sphere.apply_translation((4, 0, 0))])
    o = _orient(m)
    nb, nq = len(box.vertices), len(quad.vertices)
    assert (o[:nb] == 1).all() and (o[nb : nb + nq] == 0).all() and (o[nb + nq :] == 1).all()
    soup = box.vertices[box.faces].reshape(-1, 3)  # an STL-like soup: no corner shared
    np.testing.assert_array_equal(vertex_orientation(soup, np.arange(len(soup)).reshape(-1, 3)), 1)


def test_a_triangles_three_vertices_hold_one_flag():
    """The peel reads the flag flat from whichever vertex the backend provokes: faces
    joined through a shared vertex index whose flags differ (a closed box and an open
    triangle on one of its corners) all get 0, and no triangle's vertices differ."""
    box = trimesh.creation.box()
    extra = np.array([[2.0, 0, 0], [2.0, 1, 0]])
    m = trimesh.Trimesh(np.vstack([box.vertices, extra]), np.vstack([box.faces, [[0, 8, 9]]]), process=False)
    o = vertex_orientation(m.vertices, m.faces)
    np.testing.assert_array_equal(o, 0)
    lone = box.copy().apply_translation((0, 0, 4))
    mixed = trimesh.util.concatenate([lone, m, trimesh.creation.icosphere(1).apply_translation((5, 0, 0))])
    per_corner = vertex_orientation(mixed.vertices, mixed.faces)[mixed.faces]
    assert (per_corner == per_corner[:, :1]).all()
    assert (per_corner[: len(box.faces)] == 1).all() and (per_corner[-20:] == 1).all()


def test_a_closed_shell_around_other_geometry_is_unknown():
    """A closed box holding a sphere whole (a room and what stands in it) is a hollow
    shell, not a solid: its flags are 0, whichever way it is wound, and the sphere's stay
    +1; a sphere only dipping into a closed slab or lying beside a box leaves both +1."""
    sphere = trimesh.creation.icosphere(2, radius=0.3)
    for wound_in in (False, True):
        room = trimesh.creation.box(extents=(4.0, 3.0, 4.0))
        if wound_in:
            room.invert()
        o = _orient(trimesh.util.concatenate([room, sphere]))
        assert (o[: len(room.vertices)] == 0).all() and (o[len(room.vertices) :] == 1).all()
    slab = trimesh.creation.box(extents=(4.0, 0.1, 4.0))
    dipping = sphere.copy().apply_translation((0, 0.25, 0))  # its bottom 0.05 inside the slab
    beside = sphere.copy().apply_translation((5, 0, 0))
    np.testing.assert_array_equal(_orient(trimesh.util.concatenate([slab, dipping, beside])), 1)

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

"""A dataset folder whose meshes lie in subfolders (ShapeNet's layout) run without
--recursive is an error that says so and names the flag, before any GPU work."""

from __future__ import annotations

import pytest
import trimesh

from hbao_wgpu.batch import run_batch


def test_nested_meshes_without_recursive_get_the_hint(tmp_path):
    deep = tmp_path / "data" / "02691156" / "1a04e3eab45ca15dd86060f189eb133" / "models"
    deep.mkdir(parents=True)
    trimesh.creation.box().export(deep / "model_normalized.obj")
    with pytest.raises(ValueError, match=r"1 mesh file\(s\) lie in subfolders .*model_normalized\.obj.*--recursive"):
        run_batch(str(tmp_path / "data"), 1, tmp_path / "out")
    assert not (tmp_path / "out").exists()  # refused before anything was written


def test_an_empty_folder_says_what_it_looked_for(tmp_path):
    (tmp_path / "data").mkdir()
    (tmp_path / "data" / "notes.txt").write_text("no meshes here")
    with pytest.raises(ValueError, match=r"no mesh files found .*looked for \.obj, \.ply"):
        run_batch(str(tmp_path / "data"), 1, tmp_path / "out")
    with pytest.raises(ValueError, match="looked for"):  # recursive and still nothing: no --recursive hint
        run_batch(str(tmp_path / "data"), 1, tmp_path / "out", recursive=True)

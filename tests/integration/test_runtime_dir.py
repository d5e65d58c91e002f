"""No process that imports hbao_wgpu prints libwayland's 'XDG_RUNTIME_DIR is invalid
or not set' (hbao_wgpu/__init__.py gives it a private 0700 folder when unset), and a
folder it did not make for this user is never used."""

from __future__ import annotations

import os
import stat
import subprocess
import sys
from pathlib import Path

import hbao_wgpu

# The hbao_wgpu these tests import (the installed copy under run.sh, the checkout with
# PYTHONPATH): the blocks run against the same one.
PACKAGE_ROOT = str(Path(hbao_wgpu.__file__).resolve().parent.parent)
CODE = "import os, hbao_wgpu as hb; print(os.environ.get('XDG_RUNTIME_DIR', '')); hb.Renderer()"


def _run(tmp_path, **env_over):
    env = {**os.environ, "PYTHONPATH": PACKAGE_ROOT, "TMPDIR": str(tmp_path)}
    env.pop("XDG_RUNTIME_DIR", None)
    env.update(env_over)
    out = subprocess.run([sys.executable, "-c", CODE], env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    return out.stdout.strip().splitlines()[-1] if out.stdout.strip() else "", out.stderr


def test_unset_runtime_dir_gets_a_private_folder_and_no_noise(renderer, tmp_path):
    path, err = _run(tmp_path)
    assert "XDG_RUNTIME_DIR" not in err
    st = os.lstat(path)
    assert Path(path).parent == tmp_path and stat.S_ISDIR(st.st_mode)
    assert st.st_uid == os.getuid() and stat.S_IMODE(st.st_mode) == 0o700
    assert _run(tmp_path)[0] == path  # the next process reuses it


def test_a_set_runtime_dir_is_left_alone(renderer, tmp_path):
    mine = tmp_path / "run"
    mine.mkdir(mode=0o700)
    assert _run(tmp_path, XDG_RUNTIME_DIR=str(mine))[0] == str(mine)


def test_a_folder_not_private_is_not_used(renderer, tmp_path):
    """A folder of that name that is open to others (or a symlink planted there) is refused."""
    planted = tmp_path / f"hbao-wgpu-runtime-{os.getuid()}"
    planted.mkdir()
    planted.chmod(0o777)
    assert _run(tmp_path)[0] == ""
    planted.rmdir()
    (tmp_path / "elsewhere").mkdir(mode=0o700)
    planted.symlink_to(tmp_path / "elsewhere")
    assert _run(tmp_path)[0] == ""

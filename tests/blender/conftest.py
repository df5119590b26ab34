"""Blender test fixtures: build the extension zip with Blender's own tool, install and enable it
once per session in a throw-away extension repository, and give each test a fresh scene.

Blender's user folders point at a temporary directory (set before bpy is first imported) so the
tests never touch a real Blender configuration.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
_USER = tempfile.mkdtemp(prefix="vaopp-blender-user-")
if "bpy" not in sys.modules:
    os.environ["BLENDER_USER_RESOURCES"] = _USER

bpy = pytest.importorskip("bpy")

# The scene helpers live beside the tests (importlib mode puts no test folder on sys.path).
if str(Path(__file__).parent) not in sys.path:
    sys.path.insert(0, str(Path(__file__).parent))

REPO = "vaopp_test"
MODULE = f"bl_ext.{REPO}.vaopp"


def ext_tool() -> Path:
    tool = Path(bpy.utils.system_resource("SCRIPTS")) / "addons_core/bl_pkg/cli/blender_ext.py"
    assert tool.is_file(), f"Blender's extension tool is missing: {tool}"
    return tool


def build_zip(out_dir: Path) -> Path:
    out_dir.mkdir(parents=True, exist_ok=True)
    proc = subprocess.run([sys.executable, str(ext_tool()), "build", "--source-dir", str(ROOT),
                           "--output-dir", str(out_dir)], capture_output=True, text=True,
                          check=False)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    zips = list(out_dir.glob("vaopp-*.zip"))
    assert len(zips) == 1, proc.stdout
    return zips[0]


@pytest.fixture(scope="session")
def ext_zip(tmp_path_factory) -> Path:
    return build_zip(tmp_path_factory.mktemp("dist"))


@pytest.fixture(scope="session")
def addon(ext_zip, tmp_path_factory):
    """The installed, enabled extension's package (``bl_ext.vaopp_test.vaopp``)."""
    import addon_utils

    repo_dir = tmp_path_factory.mktemp("ext_repo")
    repos = bpy.context.preferences.extensions.repos
    repo = repos.get(REPO) if hasattr(repos, "get") else None
    if repo is None:
        repo = repos.new(name=REPO, module=REPO, custom_directory=str(repo_dir), source="USER")
    res = bpy.ops.extensions.package_install_files(filepath=str(ext_zip), repo=REPO,
                                                   enable_on_install=True)
    assert res == {"FINISHED"}, res
    mod = sys.modules.get(MODULE)
    assert mod is not None, f"{MODULE} not imported after install"
    assert addon_utils.check(MODULE)[1], "extension installed but not enabled"
    yield mod
    addon_utils.disable(MODULE)


@pytest.fixture
def scene(addon):
    """A fresh, empty file with the extension enabled; returns its scene."""
    bpy.ops.wm.read_homefile(use_empty=True)
    return bpy.context.scene


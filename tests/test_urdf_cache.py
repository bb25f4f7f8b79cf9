"""The simulator's URDF packages: one per distinct URDF content, in a bounded cache folder."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import cad.urdf as urdf_mod
from cad.urdf import cached_urdf_package
from studio.design import GripperDesign


def test_designs_that_differ_only_outside_the_urdf_share_one_cached_package(tmp_path):
    a = cached_urdf_package(GripperDesign(), root=tmp_path)
    b = cached_urdf_package(GripperDesign(mechanism="coupled"), root=tmp_path)
    c = cached_urdf_package(GripperDesign(proximal_length_mm=60.0), root=tmp_path)
    assert a == b and a != c
    assert a.is_file() and (a.parent / "meshes" / "palm.stl").is_file()
    assert sorted(p.name for p in (tmp_path / "urdf").iterdir()) == sorted({a.parent.name, c.parent.name})


def test_the_cache_folder_keeps_a_bounded_number_of_packages(tmp_path, monkeypatch):
    monkeypatch.setattr(urdf_mod, "MAX_CACHED_PACKAGES", 2)
    monkeypatch.setattr(urdf_mod, "_KEEP_RECENT_S", 0.0)
    paths = [cached_urdf_package(GripperDesign(proximal_length_mm=50.0 + i), root=tmp_path) for i in range(4)]
    left = sorted(p.name for p in (tmp_path / "urdf").iterdir())
    assert len(left) == 2 and paths[-1].parent.name in left
    assert not any(n.startswith(".partial-") for n in left)


def test_trials_in_a_process_leave_no_temporary_urdf_folders(tmp_path):
    """Each trial used to write its URDF package into a fresh temp folder that was never removed."""
    env = {**os.environ, "TMPDIR": str(tmp_path / "tmp"), "GRIPPER_STUDIO_CACHE_DIR": str(tmp_path / "cache")}
    (tmp_path / "tmp").mkdir()
    code = textwrap.dedent("""
        from studio.design import GripperDesign
        from studio.sim.world import gripper_urdf
        for i in range(3):
            gripper_urdf(GripperDesign(proximal_length_mm=55.0 + i))
    """)
    subprocess.run([sys.executable, "-c", code], env=env, check=True, timeout=300)
    assert list((tmp_path / "tmp").iterdir()) == []
    assert len(list((tmp_path / "cache" / "urdf").iterdir())) == 3

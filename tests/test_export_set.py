"""An export is one set: staged, moved into place, a manifest with the design's hash written last; a
failure mid-write leaves the previous set whole; killed runs' temporaries go on the next run."""

from __future__ import annotations

import errno
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from cad import export_set
from cad.export import export_all
from cad.export_set import MANIFEST_NAME, ExportError, design_hash, verify_export
from studio.design import GripperDesign
from studio.files import remove_stale_temporaries, write_atomic

OLD = GripperDesign()
NEW = GripperDesign().replace(proximal_length_mm=70.0)


def _files(out: Path) -> dict[str, bytes]:
    return {p.relative_to(out).as_posix(): p.read_bytes() for p in sorted(out.rglob("*")) if p.is_file()}


def test_an_export_writes_a_manifest_that_verifies_against_its_design(tmp_path):
    written = export_all(OLD, tmp_path, ("stl", "urdf"), "draft")
    manifest = verify_export(tmp_path, OLD)
    assert manifest["design_sha256"] == design_hash(OLD)
    assert set(manifest["files"]) == {w.path.relative_to(tmp_path).as_posix() for w in written}
    with pytest.raises(ExportError, match="another design"):
        verify_export(tmp_path, NEW)


def test_a_file_from_another_export_fails_the_check(tmp_path):
    export_all(OLD, tmp_path / "a", ("stl", "urdf"), "draft")
    export_all(NEW, tmp_path / "b", ("stl", "urdf"), "draft")
    (tmp_path / "a" / "stl" / "proximal.stl").write_bytes((tmp_path / "b" / "stl" / "proximal.stl").read_bytes())
    with pytest.raises(ExportError, match="proximal.stl' does not match"):
        verify_export(tmp_path / "a")


def test_a_full_disk_mid_export_leaves_the_previous_set_whole_and_no_temporaries(tmp_path, monkeypatch):
    export_all(OLD, tmp_path, ("stl", "urdf"), "draft")
    before = _files(tmp_path)
    calls = {"n": 0}
    real_fsync = os.fsync

    def full_disk(fd: int) -> None:
        calls["n"] += 1
        if calls["n"] == 5:
            raise OSError(errno.ENOSPC, "No space left on device")
        real_fsync(fd)

    monkeypatch.setattr(export_set.os, "fsync", full_disk)
    with pytest.raises(ExportError, match="No space left on device; the folder's previous export is unchanged"):
        export_all(NEW, tmp_path, ("stl", "urdf"), "draft")
    assert _files(tmp_path) == before
    verify_export(tmp_path, OLD)


def test_a_file_where_a_folder_must_go_is_refused_before_anything_is_written(tmp_path):
    (tmp_path / "urdf").write_text("in the way")
    with pytest.raises(ExportError, match="it is a file"):
        export_all(OLD, tmp_path, ("stl", "urdf"), "draft")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["urdf"]


def test_an_empty_folder_name_is_refused(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ExportError, match="''"):
        export_all(OLD, "", ("stl",), "draft")
    assert list(tmp_path.iterdir()) == []


_KILLED_WRITER = """
import os, sys, tempfile
from pathlib import Path
from studio.files import make_temp_dir, _tmp_prefix
out = Path(sys.argv[1])
make_temp_dir(out / "export")
fd, _ = tempfile.mkstemp(prefix=_tmp_prefix("gripper.urdf"), suffix=".tmp", dir=out)
os.write(fd, b"half")
print("ready", flush=True)
import time; time.sleep(600)
"""


def test_temporaries_of_a_killed_export_are_removed_by_the_next_one(tmp_path):
    proc = subprocess.Popen([sys.executable, "-c", _KILLED_WRITER, str(tmp_path)], stdout=subprocess.PIPE,
                            text=True)
    assert proc.stdout is not None and proc.stdout.readline().strip() == "ready"
    live = sorted(p.name for p in tmp_path.iterdir())
    assert len(live) == 2 and remove_stale_temporaries(tmp_path) == []  # a live writer's are kept
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=60)
    export_all(OLD, tmp_path, ("stl",), "draft")
    assert sorted(p.name for p in tmp_path.iterdir()) == [MANIFEST_NAME, "stl"]


def test_an_old_style_temporary_is_removed_once_it_is_an_hour_old(tmp_path):
    old = tmp_path / ".proximal.stl.k2j4h5g6.tmp"
    fresh = tmp_path / ".distal.stl.a1b2c3d4.tmp"
    for p in (old, fresh):
        p.write_bytes(b"x")
    hour_ago = time.time() - 3700
    os.utime(old, (hour_ago, hour_ago))
    assert remove_stale_temporaries(tmp_path) == [old]
    assert fresh.exists()


def test_the_autosave_folder_drops_temporaries_of_a_killed_studio(tmp_path):
    from studio.session import DesignStore

    proc = subprocess.Popen([sys.executable, "-c", _KILLED_WRITER, str(tmp_path)], stdout=subprocess.PIPE,
                            text=True)
    assert proc.stdout is not None and proc.stdout.readline().strip() == "ready"
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=60)
    write_atomic(tmp_path / "kept.toml", "a = 1\n")
    DesignStore(tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["kept.toml"]

"""Unwritable output paths: every command exits 2 with one line naming the path, before any long work."""

from __future__ import annotations

import errno
import os
from pathlib import Path

import pytest

from studio.cli import main

SWEEP = '[fields]\nproximal_length_mm = [50.0]\n[outputs]\nderived = true\n'


def _commands(out: str, tmp_path: Path) -> dict[str, list[str]]:
    sweep = tmp_path / "sweep.toml"
    sweep.write_text(SWEEP)
    return {
        "export": ["export", "--format", "stl", "--resolution", "draft", "--out", out],
        "simulate": ["simulate", "--object", "mug", "--out", f"{out}/t.npz"],
        "plan": ["plan", "--objects", "mug", "--per-object", "1", "--out", f"{out}/pool.npz"],
        "batch": ["batch", str(sweep), "--workers", "0", "--out", out],
        "optimise": ["optimise", "--objects", "mug", "--iterations", "1", "--per-object", "1", "--workers", "0",
                     "--out", out],
        "compare": ["compare", "--objects", "mug", "--mechanisms", "coupled", "--trial", "close", "--out", out],
        "serve": ["serve", "--port", "0", "--designs-dir", out],
    }


def _unwritable(kind: str, tmp_path: Path) -> str:
    if kind == "proc":
        return "/proc/nope"
    blocker = tmp_path / "a_file"
    blocker.write_text("not a folder")
    return str(blocker / "sub")


@pytest.mark.parametrize("kind", ["proc", "file_in_the_way"])
@pytest.mark.parametrize("command", ["export", "simulate", "plan", "batch", "optimise", "compare", "serve"])
def test_every_command_given_an_unwritable_path_exits_2_with_one_line(command, kind, tmp_path, capsys):
    out = _unwritable(kind, tmp_path)
    argv = _commands(out, tmp_path)[command]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1, err
    assert ("/proc/nope" in err) if kind == "proc" else ("a_file" in err)
    assert "Traceback" not in err


@pytest.mark.parametrize("command", ["export", "batch", "optimise", "compare", "simulate", "plan"])
def test_an_empty_out_path_is_refused_instead_of_writing_into_the_current_folder(command, tmp_path, capsys,
                                                                                monkeypatch):
    monkeypatch.chdir(tmp_path)
    argv = _commands("", tmp_path)[command]
    if command in ("simulate", "plan"):
        argv[-1] = ""
    before = sorted(os.listdir(tmp_path))
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "empty path is not allowed" in err and err.count("\n") == 1
    assert sorted(os.listdir(tmp_path)) == before


def test_an_os_error_anywhere_below_a_command_is_one_line_at_the_boundary(monkeypatch, capsys):
    from studio.commands import design as design_command

    def broken(args):
        raise OSError(errno.ENOSPC, "No space left on device", "/full/disk/file.toml")

    monkeypatch.setattr(design_command, "_fields", broken)
    assert main(["design", "fields"]) == 2
    err = capsys.readouterr().err
    assert err == "error: '/full/disk/file.toml': No space left on device\n"


def test_export_to_proc_is_refused_by_the_library_as_an_os_error(tmp_path):
    from cad.export import export_all
    from studio.design import GripperDesign

    with pytest.raises(OSError):
        export_all(GripperDesign(), "/proc/nope", ("stl",), "draft")

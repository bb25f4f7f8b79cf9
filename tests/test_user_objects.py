"""The user's object library: `studio objects import` keeps a mesh that every command then finds by name."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import pybullet_data
import pytest
import trimesh

from objects.library import get_object
from objects.user import UserLibrary
from studio.cli import main
from studio.commands.simulate import object_from_args
from studio.errors import ObjectError
from studio.session import DesignStore, Session


def _box_file(tmp_path: Path, name: str = "Spice Box.stl") -> Path:
    path = tmp_path / name
    path.write_bytes(trimesh.creation.box(extents=(40.0, 30.0, 60.0)).export(file_type="stl"))
    return path


def test_an_imported_object_joins_the_user_library_and_is_found_by_name(tmp_path, capsys):
    assert main(["objects", "import", str(_box_file(tmp_path)), "--mass-g", "25", "--json"]) == 0
    saved = json.loads(capsys.readouterr().out)["saved"]
    assert Path(saved).is_dir() and UserLibrary().names() == ["spice_box"]
    obj = get_object("spice_box")
    assert obj.mass_g == 25.0 and obj.size_mm == pytest.approx((40.0, 30.0, 60.0), abs=1e-6)
    assert main(["objects", "list", "--json"]) == 0
    assert "spice_box" in [o["name"] for o in json.loads(capsys.readouterr().out)]
    assert main(["objects", "remove", "spice_box"]) == 0
    with pytest.raises(ObjectError, match="unknown object 'spice_box'"):
        get_object("spice_box")


def test_import_refuses_a_library_name_and_a_taken_name_without_replace(tmp_path, capsys):
    assert main(["objects", "import", str(_box_file(tmp_path, "mug.stl"))]) == 2
    assert "is a library object's" in capsys.readouterr().err
    path = _box_file(tmp_path)
    assert main(["objects", "import", str(path)]) == 0
    assert main(["objects", "import", str(path)]) == 2
    assert "--replace" in capsys.readouterr().err
    assert main(["objects", "import", str(path), "--replace", "--mass-g", "9"]) == 0
    assert get_object("spice_box").mass_g == 9.0
    assert main(["objects", "import", str(_box_file(tmp_path, "other.stl")), "--check"]) == 0
    assert "other" not in UserLibrary().names()


def test_an_imported_object_plans_by_name_and_a_session_lists_it(tmp_path, capsys):
    assert main(["objects", "import", str(_box_file(tmp_path)), "--mass-g", "25"]) == 0
    capsys.readouterr()
    assert main(["plan", "--objects", "spice_box", "--per-object", "3", "--json"]) == 0
    assert "spice_box" in capsys.readouterr().out
    session = Session(store=DesignStore(tmp_path / "designs"))
    assert "spice_box" in session.object_names()
    assert session.select_object("spice_box").name == "spice_box"


@pytest.mark.slow
def test_simulate_finds_an_imported_object_by_name(tmp_path, capsys):
    assert main(["objects", "import", str(_box_file(tmp_path)), "--mass-g", "25"]) == 0
    capsys.readouterr()
    assert main(["simulate", "--object", "spice_box", "--trial", "close", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["object"] == "spice_box"


def test_an_upload_named_like_a_library_object_does_not_hide_it(tmp_path):
    session = Session(store=DesignStore(tmp_path / "designs"))
    data = trimesh.creation.icosphere(subdivisions=2, radius=20.0).export(file_type="stl")
    session.upload_object("Mug.stl", data)
    assert session.object_name == "mug_uploaded"
    session.select_object("mug")
    assert session.current_object.mass_g == get_object("mug").mass_g
    assert "mug" in session.object_names() and "mug_uploaded" in session.object_names()


def test_simulate_mesh_takes_the_units_of_the_file(capsys):
    duck = Path(pybullet_data.getDataPath()) / "duck.obj"
    # the unit rule reads the duck (largest extent 1.65) as cm, a 16 mm duck; a user can say otherwise
    ns = argparse.Namespace(mesh=str(duck), mass_g=30.0, units="auto")
    auto = object_from_args(ns)
    ns.units = "in"
    inches = object_from_args(ns)
    assert max(auto.size_mm) == pytest.approx(16.5, abs=0.1)
    assert max(inches.size_mm) == pytest.approx(2.54 * max(auto.size_mm), rel=1e-6)
    assert main(["simulate", "--mesh", str(duck), "--units", "furlong"]) == 2
    assert "--units" in capsys.readouterr().err

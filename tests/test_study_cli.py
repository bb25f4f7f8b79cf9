"""`studio study fig13`: bad settings and a folder of another study are one line and exit 2 (no trial runs)."""

from __future__ import annotations

import pytest

from studio.cli import main
from studio.study import StudyConfig
from studio.study.store import open_study_dir


@pytest.mark.parametrize(("argv", "needle"), [
    (["--gaps", "0"], "gaps=0 is not allowed"),
    (["--seeds", "0"], "seeds=0 is not allowed"),
    (["--masses-g", "3,abc"], "comma-separated numbers"),
    (["--masses-g", "-3"], "masses_g=-3.0 is not allowed"),
    (["--networks", "knot"], "networks='knot' is not allowed"),
    (["--objects", "no_such_thing"], "objects='no_such_thing' is not allowed"),
    (["--objects", "cylinder_xmm"], "cylinder_60mm"),
])
def test_a_bad_setting_is_one_line_and_exit_2(argv, needle, capsys, tmp_path):
    assert main(["study", "fig13", "--quick", "--out", str(tmp_path / "s"), *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and "\n" not in err


def test_a_folder_of_another_study_is_refused_naming_the_field(capsys, tmp_path):
    open_study_dir(tmp_path, StudyConfig.quick())
    assert main(["study", "fig13", "--quick", "--seeds", "2", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert "seeds: 1 != 2" in err and "\n" not in err

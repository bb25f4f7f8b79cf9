"""Hostile numbers and structures in --set values and design files: a DesignError naming the field and
quoting the value shortly, never another exception, never a hang."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from studio.cli import main
from studio.design import GripperDesign, apply_overrides, design_from_text, field_spec, load_design
from studio.errors import DesignError, quote
from studio.session import DesignStore, Session

HUGE_INT = "9" * 400


@pytest.mark.parametrize("text", ["inf", "-inf", "nan", "NaN", "1e400", "-1e400", HUGE_INT, "12.5", "1e-400"])
@pytest.mark.parametrize("name", ["sensor_resolution_bits", "proximal_length_mm"])
def test_a_set_value_of_any_size_or_kind_is_a_design_error_naming_the_field(name, text):
    with pytest.raises(DesignError) as info:
        apply_overrides(GripperDesign(), [f"{name}={text}"])
    assert info.value.field == name
    assert len(str(info.value)) < 200


def test_the_cli_prints_one_line_for_an_infinite_integer_field(capsys):
    assert main(["design", "show", "--set", "sensor_resolution_bits=inf"]) == 2
    err = capsys.readouterr().err
    assert err == "error: sensor_resolution_bits=inf is out of range; allowed: 8 to 16\n"


@pytest.mark.parametrize("value", [float("inf"), float("nan"), 10**400, -(10**400), [1] * 10, {"a": 1}, "12", None])
def test_a_file_value_of_any_type_is_refused_with_a_short_quote(value):
    with pytest.raises(DesignError) as info:
        field_spec("sensor_resolution_bits").check(value)
    assert len(str(info.value)) < 200


def test_a_50_megabyte_value_is_quoted_by_a_few_dozen_characters(capsys):
    big = "x" * 50_000_000
    assert main(["design", "show", "--set", f"mechanism={big}"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and len(err) < 400


def test_quote_never_recurses_or_echoes_a_huge_value():
    deep: list = []
    for _ in range(5000):
        deep = [deep]
    for value in (deep, list(range(10**6)), 10**5000, "y" * 10**6, {str(i): i for i in range(10**4)}):
        assert len(quote(value)) <= 45


def _nested(depth: int) -> str:
    return "[" * depth + "]" * depth


@pytest.mark.parametrize("fmt", ["json", "toml"])
@pytest.mark.parametrize("depth", [1000, 100_000])
def test_a_design_file_nested_deeply_is_a_design_error(fmt, depth):
    text = (f'{{"sensor_resolution_bits": {_nested(depth)}}}' if fmt == "json"
            else f"sensor_resolution_bits = {_nested(depth)}\n")
    with pytest.raises(DesignError):
        design_from_text(text, fmt)


@pytest.mark.parametrize("text", ['{"sensor_resolution_bits": Infinity}', '{"sensor_resolution_bits": NaN}',
                                  '{"sensor_resolution_bits": 1e400}', '{"sensor_resolution_bits": ' + HUGE_INT + "}",
                                  '{"sensor_resolution_bits": ' + "9" * 5000 + "}", "[1, 2]", "\"text\"",
                                  '{"schema_version": [1]}', '{"' + "k" * 10_000 + '": 1}'])
def test_a_hostile_json_design_is_a_short_design_error(text):
    with pytest.raises(DesignError) as info:
        design_from_text(text, "json")
    assert len(str(info.value)) < 2500


def test_a_design_file_that_is_a_fifo_is_refused_without_blocking(tmp_path, fifo_reader):
    fifo = tmp_path / "design.toml"
    os.mkfifo(fifo)
    error = fifo_reader(fifo, load_design)
    assert isinstance(error, DesignError) and "FIFO" in str(error)


def test_a_design_file_over_a_megabyte_is_refused_after_reading_at_most_a_megabyte(tmp_path):
    path = tmp_path / "big.toml"
    path.write_bytes(b"# " + b"x" * (3 * 1024 * 1024))
    with pytest.raises(DesignError, match="over 1048576 bytes"):
        load_design(path)


def test_a_folder_given_as_design_file_is_one_line(tmp_path, capsys):
    folder = tmp_path / "d.toml"
    folder.mkdir()
    assert main(["design", "check", str(folder)]) == 2
    assert "it is a folder" in capsys.readouterr().err


@pytest.mark.parametrize("content", [
    b'{"sensor_resolution_bits": Infinity}', ("[" * 1000 + "]" * 1000).encode(), b"\xff\xfe",
    b'{"sensor_resolution_bits": ' + b"9" * 400 + b"}",
])
def test_the_studio_open_design_file_gives_the_same_clear_error(tmp_path, content):
    session = Session(store=DesignStore(tmp_path), autosave=False)
    before = session.design
    with pytest.raises(DesignError):
        session.load_design_text(content, "json")
    with pytest.raises(DesignError):
        session.load_design_text(content.decode("utf-8", errors="replace"), "json")
    assert session.design == before


def test_the_clear_error_of_open_design_file_is_what_the_load_of_that_file_says(tmp_path):
    path = tmp_path / "bad.json"
    path.write_text(json.dumps({"sensor_resolution_bits": 1e300}))
    with pytest.raises(DesignError) as from_file:
        load_design(path)
    session = Session(store=DesignStore(tmp_path), autosave=False)
    with pytest.raises(DesignError) as from_upload:
        session.load_design_text(path.read_bytes(), "json")
    reason = "sensor_resolution_bits=1e+300 is out of range; allowed: 8 to 16"
    assert reason in str(from_file.value) and reason in str(from_upload.value)


def test_a_valid_design_file_still_loads(tmp_path):
    path = Path(tmp_path) / "ok.json"
    path.write_text(json.dumps({"schema_version": 1, "sensor_resolution_bits": 14, "proximal_length_mm": 60}))
    design = load_design(path)
    assert design.sensor_resolution_bits == 14 and isinstance(design.sensor_resolution_bits, int)
    assert design.proximal_length_mm == 60.0

"""A study's folder: `config.json` (what it runs) and `trials.jsonl` (one finished trial a line).

`studio.batch.store` keeps one JSON record per design; a study has thousands of sub-second trials,
so here every finished trial is one appended, flushed line keyed by its task, and a rerun reads
the keys back. A truncated last line (an interrupted write) is ignored and that trial reruns.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any, TextIO

from studio.files import write_atomic
from studio.jsonable import json_default
from studio.study.config import StudyConfig, StudyError

CONFIG_FILE = "config.json"
TRIALS_FILE = "trials.jsonl"


def open_study_dir(out_dir: Path, config: StudyConfig) -> None:
    """Create the folder with its config, or check that an existing one holds this same study."""
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / CONFIG_FILE
    if path.is_file():
        try:
            stored = StudyConfig.from_dict(json.loads(path.read_text(encoding="utf-8")))
        except (ValueError, TypeError) as exc:
            raise StudyError(f"{path}: not a study config ({exc}); use another --out folder") from None
        diff = stored.differences(config)
        if diff:
            raise StudyError(f"{out_dir} holds another study ({'; '.join(diff)}); use another --out folder "
                             "or the same settings to resume")
        return
    if (out_dir / TRIALS_FILE).exists():
        raise StudyError(f"{out_dir} has {TRIALS_FILE} but no {CONFIG_FILE}; use another --out folder")
    write_atomic(path, config.to_json())


def read_config(out_dir: Path) -> StudyConfig:
    path = out_dir / CONFIG_FILE
    try:
        return StudyConfig.from_dict(json.loads(path.read_text(encoding="utf-8")))
    except OSError:
        raise StudyError(f"{out_dir} is not a study folder: no {CONFIG_FILE}") from None
    except (ValueError, TypeError) as exc:
        raise StudyError(f"{path}: not a study config ({exc})") from None


def read_trials(out_dir: Path) -> dict[str, dict[str, Any]]:
    """key -> row of every finished trial (the last line of a key wins; broken lines are skipped)."""
    out: dict[str, dict[str, Any]] = {}
    try:
        with open(out_dir / TRIALS_FILE, encoding="utf-8") as f:
            for line in f:
                try:
                    row = json.loads(line)
                except ValueError:
                    continue
                if isinstance(row, dict) and isinstance(row.get("key"), str):
                    out[row["key"]] = row
    except FileNotFoundError:
        pass
    return out


class TrialLog:
    """Appends finished trials to trials.jsonl, each line flushed and synced before the next."""

    def __init__(self, out_dir: Path) -> None:
        path = out_dir / TRIALS_FILE
        self._f: TextIO = open(path, "a+", encoding="utf-8")  # noqa: SIM115 (closed by close())
        self._f.seek(0, os.SEEK_END)
        if self._f.tell() > 0:  # a line cut short by an interruption must not swallow the next one
            self._f.seek(self._f.tell() - 1)
            if self._f.read(1) != "\n":
                self._f.write("\n")

    def append(self, row: Mapping[str, Any]) -> None:
        self._f.write(json.dumps(dict(row), default=json_default) + "\n")
        self._f.flush()
        os.fsync(self._f.fileno())

    def close(self) -> None:
        self._f.close()

    def __enter__(self) -> TrialLog:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

"""Batch sweeps: a sweep file names design fields and values; every design's outputs land in one table.

A sweep file (TOML) has four tables::

    [sweep]
    combine = "grid"            # "grid": every combination of the fields' values;
                                # "zip": the i-th value of every field together (equal lengths)
    base = "base.toml"          # optional design file (relative to the sweep file); default built-in
    max_designs = 10000         # optional guard against an accidental huge grid

    [set]                       # optional: fields fixed for every design
    mechanism = "movable_pulley"

    [fields]                    # the swept fields, one value spec each
    proximal_length_mm = [50.0, 58.4, 70.0]                   # a list of values
    distal_length_mm = { start = 30.0, stop = 45.0, num = 4 }  # a range, both ends included
    knuckle_length_mm = { random = 5, seed = 7 }              # 5 uniform samples in the field's bounds
    # random takes optional lo/hi (default: the field's bounds); floats are rounded to the
    # field's step, ints are whole, choice fields draw from their choices.

    [outputs]                   # what to compute for each design (at least one)
    derived = true                                           # studio.derived.derive
    export = { formats = ["stl", "3mf", "urdf"], resolution = "draft" }   # cad.export
    quality = { objects = ["all"], per_object = 10, seed = 0 }            # grasp pool Q
    trials = { objects = ["..."], trial = "close", seed = 0 }             # studio.sim trials

`run_sweep(sweep, out_dir, runner)` evaluates every design on the runner (see `studio.engine`)
and writes, under `out_dir`:

* `designs/<design_id>.json`, one per design, written atomically as each design finishes: the
  design, its swept values, its outputs or the error that refused it;
* `designs/<design_id>/…`, the exported files of that design (moved into place whole);
* `results.csv` and `results.json`, the table with one row per sweep point, rebuilt from the
  per-design files at the end of every run.

Resumable: a rerun skips every design whose result file exists for the same outputs, so a killed
run loses at most the designs that were in flight, and never leaves a half-written file. Units are
the design's (mm, deg, N, N·mm).

The parts: `schema` (the file's shape as msgspec structs, and its error messages), `sweep` (the
axes and points), `evaluate` (one design on a worker), `store` (records and the table), `runner`
(`run_sweep`).
"""

from __future__ import annotations

from studio.batch.evaluate import DesignOutcome as DesignOutcome
from studio.batch.evaluate import DesignTask as DesignTask
from studio.batch.evaluate import evaluate_design as evaluate_design
from studio.batch.evaluate import resolve_objects as resolve_objects
from studio.batch.runner import SweepResult as SweepResult
from studio.batch.runner import design_id as design_id
from studio.batch.runner import run_sweep as run_sweep
from studio.batch.schema import COMBINE_MODES as COMBINE_MODES
from studio.batch.schema import EXPORT_FORMATS as EXPORT_FORMATS
from studio.batch.schema import MAX_DESIGNS_LIMIT as MAX_DESIGNS_LIMIT
from studio.batch.schema import MAX_SWEEP_FILE_BYTES as MAX_SWEEP_FILE_BYTES
from studio.batch.schema import OUTPUT_KINDS as OUTPUT_KINDS
from studio.batch.schema import SweepError as SweepError
from studio.batch.schema import SweepOutputs as SweepOutputs
from studio.batch.store import RESULT_VERSION as RESULT_VERSION
from studio.batch.sweep import Sweep as Sweep
from studio.batch.sweep import SweepAxis as SweepAxis
from studio.batch.sweep import load_sweep as load_sweep
from studio.batch.sweep import parse_sweep as parse_sweep

"""The report: every claim of CLAIMS gets a row in the generated page and report.md, verdicts follow the
rules from the numbers (synthetic inputs), and the page is self-contained (base64 figures, no address)."""

from __future__ import annotations

import re

from studio.study.claims import CLAIMS, DIFFERS, NOT_RESOLVED, REFUTED, REPRODUCED, VERDICTS, evaluate, fig13
from studio.study.report import Gathered, write_report


def _summary(ej_seq, ej_mp, n=20, mass_g=3.0):
    rows = []
    for net, ej in (("sequential_equal_torque", ej_seq), ("movable_pulley", ej_mp)):
        rows.append({"network": net, "object": "cylinder_50mm", "diameter_mm": 50.0, "mass_g": mass_g, "n": n,
                     "ejected": ej, "held": n - ej})
    return rows


def _spread(v):
    return {"median": v, "min": v, "max": v, "n": 5}


def _inputs():
    ratio = {"ratio": _spread(1.3468), "r_squared": _spread(1.0)}
    return {
        "design": {"pulley_ratio": 1.35, "free_closing_ratio": 1.3468},
        "pool": {"num_grasps": 774, "by_object": {"mug": 43}, "per_object": 43, "num_objects": 18,
                 "objects_with_grasps": 18},
        "sensing": {"num_scored": 54, "agreement_ratio": 42 / 54, "held_agreement_ratio": 52 / 54,
                    "confusion": {"held": {"held": 5, "dropped": 1}, "dropped": {"held": 0, "dropped": 48}}},
        "study": {"summary": _summary(12, 0),
                  "map_rows": [{"network": n, "diameter_mm": 50.0, "gap_mm": 10.0, "mass_g": "all", "n": 10,
                                "ejected_rate": r} for n, r in (("sequential_equal_torque", 0.9),
                                                                ("movable_pulley", 0.0))],
                  "conclusion": "# Fig. 13 study: conclusion\n"},
        "anneal": {"seeds": [0, 1, 2, 3, 4],
                   "best_mm": {"knuckle_length_mm": _spread(34.9), "proximal_length_mm": _spread(74.3),
                               "distal_length_mm": _spread(31.7)},
                   "best_quality": _spread(2.41), "paper_quality": _spread(0.57),
                   "readings": {"regression": ratio,
                                "regression_with_stops": {"ratio": _spread(1.5), "r_squared": _spread(0.92)},
                                "contact_regression": {"ratio": _spread(3.09), "r_squared": _spread(0.65)}},
                   "free_closing_ratio": _spread(1.3468)},
        "sensitivity": {"deciding_fields": {"finger_friction_ratio": ["-20%: hold rate outside"]},
                        "skipped_fields": ["motor_rating_side"],
                        "variants": [{"field": ""}, {"field": "finger_friction_ratio"}]},
    }


def test_every_claim_has_a_row_in_the_page_and_the_markdown(tmp_path):
    report = write_report(tmp_path, Gathered(_inputs()), static_dir=tmp_path / "static")
    page = (tmp_path / "report.html").read_text()
    md = (tmp_path / "report.md").read_text()
    assert [r.claim.id for r in report.rows] == [c.id for c in CLAIMS]
    for c in CLAIMS:
        assert f'id="claim-{c.id}"' in page
        assert c.statement in md and c.rule in md  # the row and its rule
    assert not re.search(r"(src|href)=\"(https?:)?//", page) and "<script" not in page
    assert page.count("data:image/png;base64,") == len(report.figures) >= 4
    assert (tmp_path / "static" / "pool.png").is_file() and (tmp_path / "figures" / "fig13_rates.png").is_file()
    got = {r.claim.id: r.verdict for r in report.rows}
    assert got == {"link_lengths": DIFFERS, "pool_size": REPRODUCED, "pulley_ratio_design": REPRODUCED,
                   "pulley_ratio_regression": NOT_RESOLVED, "grasp_state_sensing": NOT_RESOLVED,
                   "fig13": REPRODUCED, "ejection_map": REPRODUCED, "assumed_values": NOT_RESOLVED}


def test_fig13_verdict_follows_the_intervals():
    assert fig13({"study": {"summary": _summary(12, 0)}})[1] == REPRODUCED
    assert fig13({"study": {"summary": _summary(2, 1)}})[1] == NOT_RESOLVED  # overlapping intervals
    assert fig13({"study": {"summary": _summary(0, 12)}})[1] == REFUTED
    # apart only at the heavy mass, overlapping at the light one: the light-object claim differs
    both = _summary(1, 0) + _summary(12, 0, mass_g=300.0)
    verdict = fig13({"study": {"summary": both}})
    assert verdict[1] == DIFFERS and "only at 300 g" in verdict[2] and "at 3 g" in verdict[2]
    assert fig13({})[1] == NOT_RESOLVED


def test_missing_inputs_give_not_resolved_rows():
    rows = evaluate({})
    assert len(rows) == len(CLAIMS) and all(r.verdict in VERDICTS for r in rows)
    assert {r.verdict for r in rows} == {NOT_RESOLVED}

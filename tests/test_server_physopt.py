"""The Optimise tab's physics search through the browser's handles: the objective, the --vary ticks, the front
drawn as the run goes, and a front point loaded into the tab from the dropdown and its button."""

from __future__ import annotations

import numpy as np
import pytest

from studio.server.tab import StudioTab


def _tab(app) -> StudioTab:
    tab = app.wait_for_tabs(1)[0]
    tab.worker.wait_idle()
    return tab


def test_a_pareto_run_draws_its_front_and_a_front_point_loads_into_the_tab(app, client):
    tab = _tab(app)
    client.set_value("Object", "tennis_ball")
    client.wait_for(lambda: tab.session.object_name == "tennis_ball", timeout=60)
    for label, value in (("Objective", "Pareto front (physics)"), ("Iterations", 4), ("Population", 4),
                         ("Lift trials per object", 1), ("Grasps per object and candidate", 2),
                         ("Vary palm", True)):
        client.set_value(label, value)
    opt = tab.optimise
    client.wait_for(lambda: opt.objective == "pareto" and opt.opt_iterations.value == 4 and opt.vary() == ("palm",)
                    and opt.opt_grasps.value == 2 and opt.opt_trials.value == 1)
    client.click("Optimise link lengths")
    client.wait_for(lambda: tab.session.physics_result is not None, timeout=180)
    tab.worker.wait_idle()
    result = tab.session.physics_result
    assert result.settings.objective == "pareto" and "palm_width_mm" in result.names
    assert len(result.history) == 4 and set(result.cross) == {"chosen/pybullet", "paper/mujoco", "paper/pybullet"}
    assert opt.opt_front.visible and np.asarray(opt.opt_front.image).ndim == 3
    assert len(opt.opt_point.options) == len(result.front) >= 1 and not opt.opt_load.disabled
    assert "Wilson 95 %" in opt.opt_info.content
    label = opt.opt_point.options[-1]
    index = int(label.split(":")[0].lstrip("#"))
    want = result.design(index)
    assert want != tab.session.design
    client.set_value("Front point", label)
    client.wait_for(lambda: opt.opt_point.value == label)
    client.click("Load this front point")
    client.wait_for(lambda: tab.session.design == want, timeout=60)
    tab.worker.wait_idle()
    assert tab.fields["palm_width_mm"].value == pytest.approx(want.palm_width_mm)
    assert tab.fields["proximal_length_mm"].value == pytest.approx(want.proximal_length_mm)


def test_the_session_applies_a_front_point_as_one_undo_step(tmp_path):
    from studio.design import GripperDesign
    from studio.errors import StudioError
    from studio.session import DesignStore, Session

    session = Session(store=DesignStore(tmp_path / "designs"))
    session.select_object("tennis_ball")
    with pytest.raises(StudioError, match="physics optimiser first"):
        session.use_front_point(0)
    seen: list[int] = []
    result = session.optimise_physics("hold", per_object=1, population=2, iterations=2, cross_check=False,
                                      on_generation=lambda history, _g: seen.append(len(history)))
    assert seen == [2] and len(result.history) == 2 and result.chosen is not None
    with pytest.raises(StudioError, match="allowed: 0 to 1"):
        session.use_front_point(5)
    session.use_front_point(result.chosen)
    assert session.design == result.design(result.chosen) != GripperDesign()
    session.undo()
    assert session.design == GripperDesign()

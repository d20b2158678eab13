"""A flow protocol that chooses its own arrest (``FlowProtocol.arrest_at``) on every engine: a drainage
arrested at half its flow time, registered for the test only, through a crash and ``resume``; ``granel
study --flow auto`` on its run takes the run's own protocol and its arrest."""

from __future__ import annotations

import numpy as np
import pytest

import granel
import granel.model.scenario as scenario_module
from granel.model.flows import FLOW_PROTOCOLS, Drain
from granel.simulation.driver import simulate
from granel.simulation.engines import make_engine
from granel.study.numbers import Numbers
from granel.study.on_run import KEY, study

from .conftest import simulate_until_crash, tiny_drain

pytestmark = [pytest.mark.engine, pytest.mark.filterwarnings("ignore:the packing did not settle")]


class HalfDrain(Drain):
    """The drainage with its slit closed again at half of ``protocol.flow_time``."""

    name = "half-drain"
    description = "drain, the slit closed again at flow_time / 2"

    def arrest_at(self, scenario) -> float:
        return min(scenario.protocol.arrest_time, 0.5 * scenario.protocol.flow_time)


@pytest.fixture
def half_drain(monkeypatch):
    monkeypatch.setitem(FLOW_PROTOCOLS, HalfDrain.name, HalfDrain())
    monkeypatch.setattr(scenario_module, "FLOWS", tuple(FLOW_PROTOCOLS))
    return HalfDrain.name


def test_a_protocol_s_own_arrest_is_kept_across_a_resume_and_by_the_study(engine_name, drain, half_drain,
                                                                          tmp_path, monkeypatch):
    scenario = tiny_drain(protocol__flow=half_drain, protocol__flow_time=6.0)
    assert scenario.flow_protocol().arrest_at(scenario) == 3.0 and scenario.protocol.arrest_time > 6.0
    out = tmp_path / "half.h5"
    # frames 0 .. 1.4 written; dies writing t = 1.6, before the arrest
    simulate_until_crash(monkeypatch, 8, scenario, engine_name, out, packing=drain["packing"])
    summary = simulate(scenario, make_engine(engine_name), out, resume=True)
    with granel.load(out) as run:
        times, counts, last = np.asarray(run.times), np.asarray(run.particle_counts), run[-1]
    assert np.allclose(times, np.arange(31) * 0.2), "no gap and no duplicate"
    assert len(set(counts[times >= 3.0 + 2.2])) == 1, counts  # closed at 3.0: nothing leaves after the fall
    assert counts[times < 3.0 - 1e-9][-1] > counts[-1] and summary.deleted == counts[0] - counts[-1]
    assert np.all(last.x[:, 2] > 0), "nobody left below the base"
    c = last.contacts
    on_slit = c.is_wall & (np.abs(c.point[:, 0]) < 0.5 * scenario.geometry.orifice_width - 0.5) & \
        (np.abs(c.point[:, 2]) < 1e-6)
    assert on_slit.sum() > 5, "particles rest on the closed slit"
    study(out, tmp_path / "study", progress=False)
    numbers = Numbers.load(tmp_path / "study" / "numbers.json")
    assert numbers.flows[KEY].arrest_time == 3.0, "the study knows the protocol's arrest"
    assert "protocol.flow = half-drain" in (tmp_path / "study" / "report.md").read_text()

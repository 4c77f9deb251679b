"""The world's period in substeps (the realtime clock's building block) and control phases."""
import collections

from world_sim.scenario import load_scenario, parse_scenario
from world_sim.sim import WorldSim
from world_sim.warehouse import warehouse


def _drive(sim: WorldSim) -> None:
    for i, a in enumerate(sim.scenario.agents):
        sim.command(a.id, 0.3, 0.1 * (i % 3 - 1))


def test_a_period_in_substeps_is_the_period_in_one_step():
    whole, parts = (WorldSim(load_scenario("paper-crossroad")) for _ in range(2))
    for sim in (whole, parts):
        _drive(sim)
    for _ in range(20):
        whole.step()
        for j in range(parts.substeps):
            assert abs(parts.t - (parts.tick * parts.scenario.dt + j * parts.h)) < 1e-12
            parts.substep()
        parts.end_period()
    assert whole.tick == parts.tick == 20 and parts.sub == 0
    assert whole.truth() == parts.truth()


def test_end_period_refuses_an_unfinished_period():
    sim = WorldSim(load_scenario("paper-crossroad"))
    sim.substep()
    try:
        sim.end_period()
    except RuntimeError as exc:
        assert "substeps" in str(exc)
    else:
        raise AssertionError("end_period accepted a partial period")


def test_staggered_phases_spread_the_fleet_evenly_over_the_period():
    sim = WorldSim(parse_scenario(warehouse(16, seed=0), "w"))
    assert {sim.phase(a.id) for a in sim.scenario.agents} == {0}      # aligned by default
    sim.staggered = True
    count = collections.Counter(sim.phase(a.id) for a in sim.scenario.agents)
    assert set(count) == set(range(sim.substeps))
    assert max(count.values()) - min(count.values()) <= 1

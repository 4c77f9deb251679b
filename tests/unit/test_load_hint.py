"""`agv-fleet run --realtime` says when a fleet is too big for this box's cores with the
default profile, and which flags halve an agent's CPU (agv_tools.launcher.load_hint)."""
from agv_tools.launcher import BIG_FLEET_FLAGS, LARGE_FLEET_FLAGS, load_hint

from world_sim.scenario import apply_settings, parse_scenario
from world_sim.warehouse import warehouse


def _fleet(n: int, *settings: str, mapping: str | None = None):
    data = apply_settings(warehouse(n, seed=1), settings)
    sc = parse_scenario(data, "w")
    return sc.with_overrides(mapping=mapping) if mapping else sc


def test_sixteen_camera_agvs_on_two_cores_get_the_big_fleet_hint():
    hint = load_hint(_fleet(16), cores=2)
    assert hint is not None and "16 camera-mapping AGVs" in hint and BIG_FLEET_FLAGS in hint


BIG = ("planner.replan_every=2", "mapping.pixel_stride=2")
LARGE = ("planner.replan_every=3", "mapping.pixel_stride=2", "camera.rate_hz=2.5")


def test_thirty_two_on_two_cores_get_the_large_fleet_hint_whatever_cheaper_profile_they_miss():
    for settings in ((), BIG, LARGE[:2]):
        hint = load_hint(_fleet(32, *settings), cores=2)
        assert hint is not None and LARGE_FLEET_FLAGS in hint, settings
    assert load_hint(_fleet(32, *LARGE), cores=2) is None
    assert load_hint(_fleet(32, *BIG), cores=4) is None


def test_no_hint_below_the_cliff_with_the_big_fleet_profile_or_with_a_prior_map():
    assert load_hint(_fleet(8), cores=2) is None
    assert load_hint(_fleet(16), cores=4) is None
    assert load_hint(_fleet(16, "planner.replan_every=2", "mapping.pixel_stride=2"),
                     cores=2) is None
    assert load_hint(_fleet(16, mapping="prior"), cores=2) is None

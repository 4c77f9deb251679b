"""The Foxglove layout of a fleet's channels (agv_tools.foxglove_scene), built with the SDK's
layout types: a 3D panel, the first AGV's depth image, plots of v, omega and the nearest gap,
and the event log. deploy/foxglove/agv-fleet.json is `layout(["agv1", ... "agv4"])`;
`run --foxglove` writes one for its own fleet beside its other results.
"""
from __future__ import annotations

import foxglove.layouts as fl
from agv_tools.foxglove_scene import WORLD

DEPLOY_AGENTS = ("agv1", "agv2", "agv3", "agv4")


def layout(agents) -> fl.Layout:
    agents = list(agents)
    shown = {t: fl.BaseRendererBaseSettings(visible=True)
             for t in ["/world/obstacles", "/world/links"] + [f"/{a}/scene" for a in agents]}
    for a in agents:     # occupancy 0 (free) white .. 100 (occupied) black, half transparent
        shown[f"/{a}/map"] = fl.BaseRendererGridTopicSettings(
            visible=True, color_mode="gradient", color_field="occupancy",
            gradient=("#ffffff", "#000000"), min_value=0.0, max_value=100.0,
            explicit_alpha=0.5, interpolation_method="nearestNeighbor")
    three_d = fl.ThreeDeePanel(title="fleet", config=fl.ThreeDeeConfig(
        fixed_frame=WORLD, follow_tf=WORLD, follow_mode="follow-none", topics=shown))
    first = agents[0] if agents else "agv1"
    image = fl.ImagePanel(title=f"{first} depth", config=fl.ImageConfig(
        image_mode=fl.ImageModeConfig(image_topic=f"/{first}/camera/depth",
                                      calibration_topic=f"/{first}/camera/calibration")))

    def plot(title: str, paths: list[tuple[str, str]]) -> fl.PlotPanel:
        return fl.PlotPanel(title=title, config=fl.PlotConfig(
            paths=[fl.PlotSeries(value=v, label=label) for v, label in paths],
            show_legend=True))

    v = plot("v [m/s]", [(f"/{a}/state.v", a) for a in agents])
    w = plot("ω [rad/s]", [(f"/{a}/state.w", a) for a in agents])
    gap = plot("gap to the nearest AGV [m]",
               [(f"/fleet/gaps.agents.{a}", a) for a in agents] + [("/fleet/gaps.min_m", "min")])
    log = fl.LogPanel(title="events", config=fl.LogConfig(topic_to_render="/events"))
    right = fl.SplitContainer(direction="column", items=[
        fl.SplitItem(content=image), fl.SplitItem(content=v), fl.SplitItem(content=w),
        fl.SplitItem(content=gap), fl.SplitItem(content=log)])
    return fl.Layout(content=fl.SplitContainer(direction="row", items=[
        fl.SplitItem(proportion=3, content=three_d), fl.SplitItem(proportion=2, content=right)]))


def layout_json(agents) -> str:
    import json

    return json.dumps(json.loads(layout(agents).to_json()), indent=2) + "\n"

"""The Foxglove layout of a cpsnav run (ours), for run.mcap and the live view alike.

Built with foxglove-sdk's typed layout model (foxglove.layouts, the `live` extra) for the
paper's graph (nodes plant, sensor, guidance, controller, monitor): a 3D view from above
with the robot (/plant/pose), the controller's reference (/controller/reference/pose) and
the obstacles (/scene); the depth image (/sensor/frame); s1 and s2 (28); the monitor's margins
of (56)-(57), (54)-(55) and the signed check; the fates of the two wireless links.
`python -m cpsnav.record.foxglove_layout [FILE]` writes it (default configs/foxglove/cpsnav.json,
the file in the repo; a test checks that the two agree).
"""

import argparse
import json
import sys
from pathlib import Path

from cpsnav.atomic import write_bytes_atomic
from cpsnav.record.live import LAYOUT
from cpsnav.record.mcap_out import WORLD_FRAME

ROBOT, REFERENCE, SCENE = "/plant/pose", "/controller/reference/pose", "/scene"
DEPTH, SIGNALS, FATES = "/sensor/frame", "/monitor/signals", "/channel/fates"
WIRELESS = ("sensor.frame->guidance.frame", "controller.cmd->plant.cmd")
DEPTH_MAX_MM = 5000.0  # white in the depth image: the far end of the Kinect's range


def layout():
    """The layout (a foxglove.layouts.Layout)."""
    import foxglove.layouts as fl

    scene = fl.ThreeDeePanel(title="robot, reference and obstacles", config=fl.ThreeDeeConfig(
        follow_tf=WORLD_FRAME, fixed_frame=WORLD_FRAME,
        camera_state=fl.ThreeDeeCameraState(perspective=False, distance=9.0,
                                            target_offset=(2.5, 0.0, 0.0)),
        layers={"grid": fl.BaseRendererGridLayerSettings(instance_id="grid", frame_id=WORLD_FRAME,
                                                         size=12, divisions=12)},
        topics={
            ROBOT: fl.BaseRendererPoseTopicSettings(visible=True, type="arrow",
                                                    color="#1f77b4ff",
                                                    arrow_scale=(0.4, 0.12, 0.12)),
            REFERENCE: fl.BaseRendererPoseTopicSettings(visible=True, type="arrow",
                                                        color="#ff7f0eff",
                                                        arrow_scale=(0.3, 0.08, 0.08)),
            SCENE: fl.BaseRendererSceneUpdateTopicSettings(visible=True),
        }))
    depth = fl.ImagePanel(title="depth image (mm)", config=fl.ImageConfig(
        image_mode=fl.ImageModeConfig(image_topic=DEPTH, min_value=0.0,
                                      max_value=DEPTH_MAX_MM)))
    surfaces = fl.PlotPanel(title="sliding surfaces s1, s2 (28)", config=fl.PlotConfig(paths=[
        fl.PlotSeries(value=f"{SIGNALS}.s1", label="s1"),
        fl.PlotSeries(value=f"{SIGNALS}.s2", label="s2")]))
    margins = fl.PlotPanel(title="monitor margins (> 0: holds)", config=fl.PlotConfig(paths=[
        fl.PlotSeries(value=f"{SIGNALS}.margin_paper", label="paper (56)-(57)"),
        fl.PlotSeries(value=f"{SIGNALS}.margin_reaching", label="reaching (54)-(55)"),
        fl.PlotSeries(value=f"{SIGNALS}.margin_signed", label="signed (ours)")]))
    fates = fl.StateTransitionsPanel(title="packet fates", config=fl.StateTransitionsConfig(
        paths=[fl.StateTransitionsSeries(value=f'{FATES}{{link=="{link}"}}.fate', label=link)
               for link in WIRELESS]))

    def column(*panels):
        return fl.SplitContainer(direction="column",
                                 items=[fl.SplitItem(content=p) for p in panels])

    return fl.Layout(content=fl.SplitContainer(direction="row", items=[
        fl.SplitItem(proportion=3, content=fl.SplitContainer(direction="column", items=[
            fl.SplitItem(proportion=2, content=scene), fl.SplitItem(content=depth)])),
        fl.SplitItem(proportion=2, content=column(surfaces, margins, fates)),
    ]))


def layout_json() -> bytes:
    """The layout as the file holds it: indented JSON, one final newline."""
    return json.dumps(json.loads(layout().to_json()), indent=2).encode() + b"\n"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m cpsnav.record.foxglove_layout",
                                description="write the Foxglove layout of a cpsnav run")
    p.add_argument("file", nargs="?", default=LAYOUT, type=Path)
    args = p.parse_args(argv)
    write_bytes_atomic(args.file, layout_json())
    print(args.file)
    return 0


if __name__ == "__main__":
    sys.exit(main())

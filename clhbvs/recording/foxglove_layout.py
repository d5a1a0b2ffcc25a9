"""A Foxglove layout for a run (its log.mcap, or `clhbvs run --foxglove` live), built with
foxglove-sdk's layout classes: on the left the 3-D scene (/tf, the Panda's meshes on /robot, the
tag's pose) above the camera image; on the right a tab per tab of the Rerun view (panels.py), a
Plot panel per panel, titled, its series named with the paper's symbols.

    python -m clhbvs.recording.foxglove_layout > docs/foxglove-layout.json

(Foxglove: Layouts → Import from file.) Generated from the same table as the Rerun view and the
MCAP channels, so the three name the same series.
"""

from __future__ import annotations

import json

from clhbvs.recording import topics
from clhbvs.recording.panels import TABS, Panel


def _plot(panel: Panel):
    import foxglove.layouts as fl

    return fl.PlotPanel(
        title=panel.title,
        config=fl.PlotConfig(
            paths=[
                fl.PlotSeries(
                    value=f"/plots/{panel.key}.data[{i}]",
                    label=name,
                    timestamp_method="receiveTime",  # the log time: simulated time
                )
                for i, (_, name) in enumerate(panel.series)
            ],
            show_legend=True,
            legend_display="top",
            show_x_axis_labels=True,
            show_y_axis_labels=True,
            is_synced=True,
            x_axis_val="timestamp",
        ),
    )


def _column(panels):
    import foxglove.layouts as fl

    return fl.SplitContainer(direction="column", items=[fl.SplitItem(content=p) for p in panels])


def build():
    """The layout, a foxglove.layouts.Layout."""
    import foxglove.layouts as fl

    scene = fl.ThreeDeePanel(
        title="scene: the Panda, the tag, the true camera and where θ̂ puts it",
        config=fl.ThreeDeeConfig(
            follow_tf="base",
            topics={
                t: fl.BaseRendererPoseTopicSettings(visible=True)
                if t == topics.TAG_POSE
                else fl.BaseRendererSceneUpdateTopicSettings(visible=True)
                for t in (topics.ROBOT, topics.TAG_POSE)
            },
            camera_state=fl.ThreeDeeCameraState(
                distance=3.0, perspective=True, phi=60.0, theta_offset=45.0
            ),
        ),
    )
    image = fl.ImagePanel(
        title="camera image (rendered camera)",
        config=fl.ImageConfig(
            image_mode=fl.ImageModeConfig(
                image_topic=topics.CAMERA_IMAGE, calibration_topic=topics.CAMERA_CALIBRATION
            )
        ),
    )
    tabs = fl.TabContainer(
        tabs=[
            fl.TabItem(title=name, content=_column([_plot(p) for p in panels]))
            for name, panels in TABS.items()
        ]
    )
    left = fl.SplitContainer(
        direction="column",
        items=[fl.SplitItem(proportion=2, content=scene), fl.SplitItem(content=image)],
    )
    return fl.Layout(
        content=fl.SplitContainer(
            direction="row",
            items=[
                fl.SplitItem(proportion=1, content=left),
                fl.SplitItem(proportion=2, content=tabs),
            ],
        )
    )


def layout() -> dict:
    """The layout as Foxglove imports it (JSON)."""
    return json.loads(build().to_json())


if __name__ == "__main__":
    print(json.dumps(layout(), indent=2, ensure_ascii=False))

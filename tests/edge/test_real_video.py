"""The real bgslibrary traffic videos run through the edge pipeline; vehicles give blobs."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from darkpath.edge.pipeline import EdgeParams, EdgePipeline
from darkpath.edge.sources import open_source
from darkpath.schemas.config import BackgroundConfig


@pytest.mark.parametrize(("name", "n_frames", "colour"),
                         [("video.avi", 250, False), ("video.avi", 150, True),
                          ("video02.avi", 250, False), ("video03.avi", 250, True)])
def test_traffic_video_runs_and_vehicles_make_blobs(shared_data: Path, name: str,
                                                    n_frames: int, colour: bool) -> None:
    src = open_source(shared_data / "bgslibrary_traffic" / name, "traffic")
    p = EdgePipeline(EdgeParams(background=BackgroundConfig(color=colour)))
    counts, big, states, fg_frac = [], 0, set(), []
    for fr in src:
        if fr.index >= n_frames:
            break
        img = cv2.resize(fr.image, (640, 480))
        blobs = p.process(img)
        states.add(p.state)
        if p.state == "running":
            counts.append(len(blobs))
            fg_frac.append(float(blobs.area_px.sum()) / (640 * 480))
            big += int(len(blobs) > 0 and blobs.area_px.max() > 1500)
            assert blobs.bbox.shape == (len(blobs), 4)
            assert np.all(blobs.bbox[:, 2] > blobs.bbox[:, 0])
            assert np.all((blobs.marker >= 0) & (blobs.marker <= 1))
    src.close()
    assert "running" in states
    per_frame = np.array(counts)
    # vehicles pass in every clip: many frames show a vehicle-sized blob...
    assert big >= 0.3 * len(per_frame), f"{big} of {len(per_frame)} frames with a vehicle blob"
    # ...and the model is not drowning in noise: blobs cover a small part of the road view
    assert np.median(fg_frac) < 0.12, f"median blob cover {np.median(fg_frac):.2f}"
    assert np.median(per_frame) <= 30, f"median {np.median(per_frame)} blobs per frame"

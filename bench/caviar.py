"""bench/caviar: the edge's people on the real CAVIAR clip, per background model.

    python bench/caviar.py

Runs edge/pipeline.py with the documented defaults and ``background.model`` w4, mog2 and
knn over ../shared/data/caviar_front (people in view from the first frame) and scores the 20
hand-marked frames of tests/data/caviar_front_people.csv: recall (marked people with a blob's
foot point on them) and false blobs per frame (tests/data/README.md has the matching rule).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from darkpath.edge.pipeline import EdgeParams, EdgePipeline  # noqa: E402
from darkpath.schemas.config import BackgroundConfig  # noqa: E402
from tests.edge.caviar_marks import CLIP, score_clip  # noqa: E402


def main() -> None:
    if not CLIP.exists():
        sys.exit(f"{CLIP} is absent")
    cv2.setNumThreads(1)
    print(f"bench/caviar: {CLIP.name}, 20 hand-marked frames, documented defaults")
    for model in ("w4", "mog2", "knn"):
        p = EdgePipeline(EdgeParams(background=BackgroundConfig(model=model), fps=25.0))
        t0 = time.perf_counter()

        def foot_px(frame: np.ndarray, p: EdgePipeline = p) -> np.ndarray:
            return p.process(frame).foot_px

        sc = score_clip(foot_px)
        wall = time.perf_counter() - t0
        print(f"  {model:4s}: recall {sc.recall:.3f} ({sc.found}/{sc.people}), "
              f"{sc.false_per_frame:.2f} false blobs/frame ({sc.false_blobs} in {sc.frames}), "
              f"{wall:.1f} s for the clip")


if __name__ == "__main__":
    main()

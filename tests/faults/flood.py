"""A camera flooding its own blobs key, run as its own process by the hostile-input test.

In the test's process the flood would starve the walker thread of the interpreter on a loaded
machine, and the walker's track would end for a reason that is not fusion's.
Usage: ``python -m tests.faults.flood SITE_FILE CAMERA SECONDS``; prints the batches sent.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

from darkpath.schemas import keys
from darkpath.schemas.codec import encode
from darkpath.schemas.config import load_site
from tests.faults.harness import blob_batch, client


def flood(site_file: Path, camera: str, seconds: float) -> int:
    site = load_site(site_file)
    with client(site, f"camera-{camera}") as session:
        pub = session.declare_publisher(keys.blobs(site.site, camera))
        n, end = 0, time.monotonic() + seconds
        while time.monotonic() < end:
            pub.put(encode(blob_batch(site.site, camera, n, time.time(), np.array([[4.5, 0.5]]))))
            n += 1
            if n % 40 == 0:
                time.sleep(0.01)
        pub.undeclare()
    return n


if __name__ == "__main__":
    print(flood(Path(sys.argv[1]), sys.argv[2], float(sys.argv[3])))

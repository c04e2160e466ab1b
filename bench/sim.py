"""Benchmark: rendering two 640x480 arena cameras (guard + intruder), one core.

Times are CPU seconds of this process (time.process_time), so that other load on the machine
does not count. Anchor: real time at 15 fps (a frame of both cameras every 1/15 s); target >= 10x real time.
Also times the same frames rendered *and* MJPG-encoded (what make_run does) and, as a
second anchor in the same run, the bare cost of copying and encoding the static background
(the floor any video-writing simulator pays), then prints the ratios.

    .venv/bin/python bench/sim.py [--frames 300]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time

# this file is named sim.py: keep its folder off the path so `import sim` finds the package
sys.path[:] = [p for p in sys.path if os.path.abspath(p or ".") != os.path.dirname(
    os.path.abspath(__file__))]

import cv2  # noqa: E402
import numpy as np  # noqa: E402

from darkpath.sim.experiment import _site_and_renderers, simulate  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=300)
    args = ap.parse_args()
    cv2.setNumThreads(1)
    t0 = time.process_time()
    site, rends = _site_and_renderers("arena", 0)
    t_static = time.process_time() - t0
    sc = simulate(site, label="covert", seed=3)
    actors = sc.actors
    apps = [a.appearance for a in actors]
    ks = [k for k in range(sc.n_frames) if all(a.track.present[k] for a in actors)][: args.frames]
    states = [np.array([[a.track.x[k], a.track.y[k], a.track.heading[k], a.track.crouched[k],
                         a.track.gait[k], a.track.stride[k], a.shadow] for a in actors])
              for k in ks]
    n = len(states)
    for r in rends:  # warm up
        r.render(states[0], apps)

    t = time.process_time()
    for i, s in enumerate(states):
        for r in rends:
            r.render(s, apps, gain=1.0 + 0.01 * np.sin(i), noise_index=i)
    t_render = time.process_time() - t

    tmp = tempfile.mkdtemp()
    writers = [cv2.VideoWriter(os.path.join(tmp, f"{r.cam.name}.avi"),
                               cv2.VideoWriter.fourcc(*"MJPG"), 15.0, r.cam.image_size)
               for r in rends]
    for w in writers:
        w.set(cv2.VIDEOWRITER_PROP_QUALITY, 85)
    t = time.process_time()
    for i, s in enumerate(states):
        for r, w in zip(rends, writers, strict=True):
            img, _ = r.render(s, apps, gain=1.0, noise_index=i)
            w.write(img)
    t_both = time.process_time() - t
    t = time.process_time()
    for _ in range(n):
        for r, w in zip(rends, writers, strict=True):
            w.write(r.bg.copy())
    t_anchor = time.process_time() - t
    for w in writers:
        w.release()

    real = n / 15.0
    print(f"static background + depth for 2 cameras: {t_static:.2f} s (once per site)")
    print(f"{n} frames x 2 cameras, {len(actors)} actors")
    print(f"render only:        {1e3 * t_render / (2 * n):6.2f} ms/camera-frame, "
          f"{real / t_render:6.1f}x real time at 15 fps (target >= 10x)")
    print(f"render + MJPG:      {1e3 * t_both / (2 * n):6.2f} ms/camera-frame, "
          f"{real / t_both:6.1f}x real time")
    print(f"anchor copy + MJPG: {1e3 * t_anchor / (2 * n):6.2f} ms/camera-frame; "
          f"render + MJPG costs {t_both / t_anchor:.2f}x the anchor")
    print(f"load average at the end: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()

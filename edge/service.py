"""The edge agent: one camera's frames -> ground-plane blobs on Zenoh.

A worker thread reads the source (blocking OpenCV I/O, pacing) and runs the pipeline; each
frame becomes one BlobBatch on ``darkpath/<site>/edge/<camera>/blobs`` with its capture time,
the session's epoch (new at each start) and its sequence number (from 0 in each epoch). While
nothing can receive them (no router, or no fusion subscribed yet) batches wait in a bounded
backlog (edge/backlog.py) and go out, oldest first, right after the next one. The loop answers
``darkpath/<site>/edge/<camera>/frame`` (latest frame as JPEG, ``?mask=1`` adds the foreground
mask as PNG) and publishes the status.
"""

from __future__ import annotations

import threading
import time
from collections import deque

import cv2
import numpy as np
import zenoh

from darkpath.bus.credentials import camera_identity
from darkpath.bus.service import Service
from darkpath.edge.backlog import Backlog
from darkpath.edge.configure import edge_params
from darkpath.edge.pipeline import BlobArrays, EdgePipeline
from darkpath.edge.sources import FrameSource, SourceError, open_source
from darkpath.schemas import keys
from darkpath.schemas.codec import encode
from darkpath.schemas.config import SiteConfig
from darkpath.schemas.models import BlobBatch, EdgeFrame


def blob_batch(site: str, camera: str, epoch: int, seq: int, t: float, size: tuple[int, int],
               blobs, state: str) -> BlobBatch:
    return BlobBatch(
        site=site, camera=camera, epoch=epoch, seq=seq, t=t, image_size=size,
        ground_xy=blobs.ground_xy, bbox=blobs.bbox, foot_px=blobs.foot_px,
        area_px=blobs.area_px, area_m2=blobs.area_m2, marker=blobs.marker,
        foot_hidden=blobs.foot_hidden, ground_cov=blobs.ground_cov,
        state=state if state in ("training", "running", "calibrating") else "running",
    )


class EdgeService(Service):
    name = "edge"

    def __init__(self, site: SiteConfig, camera: str, instance: str | None = None,
                 exit_at_end: bool = False, start_at: float | None = None) -> None:
        """``start_at``: the shared wall-clock start of file sources (default: the site's)."""
        super().__init__(site, instance or camera)
        self.camera = camera
        self.identity = camera_identity(camera)
        self.cam = site.camera(camera)
        self.exit_at_end = exit_at_end
        self.pipeline = EdgePipeline(edge_params(self.cam, site), progress=self._progress)
        if site.map is None or not site.map.path.is_file():  # the edge's feet differ without it
            self.log.warning("%s: no hidden-foot test (edge/occluders.py): obstacles do not "
                             "correct its foot points", "no map in the site file" if site.map is None
                             else f"map {site.map.path} is not on this host")
        self.source: FrameSource | None = None
        self._latest: tuple[int, float, np.ndarray, np.ndarray | None, BlobArrays] | None = None
        self._lock = threading.Lock()
        self._frame_times: deque[float] = deque(maxlen=60)
        self._blob_counts: deque[int] = deque(maxlen=60)
        self._ended = threading.Event()
        self.start_at = start_at if start_at is not None else (
            site.start_at.timestamp() if site.start_at is not None else None)
        self.backlog = Backlog(self.cam.backlog.max_bytes, self.cam.backlog.max_age_s)
        self._send_lock = threading.Lock()

    def _progress(self, done: int, total: int) -> None:
        if done == total or done % max(total // 4, 1) == 0:
            self.log.info("training background model: %d/%d frames", done, total)

    async def setup(self) -> None:
        self.blobs_pub = self.publisher(keys.blobs(self.site.site, self.camera))
        self.queryable(keys.edge_frame(self.site.site, self.camera), self.answer_frame)
        try:
            self.source = open_source(
                self.cam.source, self.camera, fps=self.cam.fps, pace=self.cam.pace,
                loop=self.cam.loop, start_time=self.cam.start_time, speed=self.cam.speed,
                start_at=self.start_at,
            )
        except SourceError as exc:
            self.log.error("%s", exc)
            raise
        self.worker = threading.Thread(target=self._work, name=f"edge-{self.camera}", daemon=True)
        self.worker.start()

    def _work(self) -> None:
        assert self.source is not None and self.stopping is not None
        size = self.cam.image_size
        seq = 0
        try:
            for frame in self.source:
                if self.stopping.is_set():
                    break
                img = frame.image
                h, w = img.shape[:2]
                if (w, h) != size:
                    self.count("resized")
                    img = cv2.resize(img, size, interpolation=cv2.INTER_AREA)
                try:
                    blobs = self.pipeline.process(img)
                except ValueError as exc:
                    self.count("frames_rejected")
                    self.log.warning("frame %d rejected: %s", frame.index, exc)
                    continue
                batch = blob_batch(self.site.site, self.camera, self.epoch, seq, frame.capture_time,
                                   size, blobs, self.pipeline.state)
                self.send(encode(batch))
                self.count("blobs", len(blobs))
                seq += 1
                self._frame_times.append(time.monotonic())
                self._blob_counts.append(len(blobs))
                with self._lock:
                    self._latest = (seq - 1, frame.capture_time, img, self.pipeline.foreground, blobs)
        except Exception:
            self.count("worker_errors")
            self.log.exception("frame loop failed")
        finally:
            self._ended.set()
            self.state = "ended"
            self.log.info("source ended after %d frames", seq)
            if self.exit_at_end:
                self.request_stop()

    def deliverable(self) -> bool:
        """A batch put now reaches a fusion: the router is there and a subscriber matches."""
        return self.connection == "connected" and bool(self.blobs_pub.matching_status.matching)  # type: ignore[attr-defined]

    def send(self, payload: bytes | None) -> None:
        """Publish ``payload``, then the held batches oldest first (the present is not kept
        waiting behind an outage's backlog), or hold it while it would reach nobody; None only
        sends what is held."""
        now = time.monotonic()
        with self._send_lock:
            if not self.deliverable():
                if payload is not None:
                    self.backlog.add(payload, now)
                    self.count("backlog_held")
                return
            if payload is not None:
                self.blobs_pub.put(payload)
                self.count("out.blobs")
            held = self.backlog.take(now)
            for p in held:
                self.blobs_pub.put(p)
            if held:
                self.count("backlog_sent", len(held))
                self.count("out.blobs", len(held))
                self.log.info("sent %d held batches", len(held))

    def on_connection(self, state: str) -> None:
        if state == "connected" and len(self.backlog):
            threading.Thread(target=self.send, args=(None,), daemon=True).start()

    def answer_frame(self, query: zenoh.Query) -> None:
        with self._lock:
            latest = self._latest
        if latest is None:
            raise ValueError(f"no frame from {self.camera} yet")
        seq, t, img, mask, blobs = latest
        ok, jpeg = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, 85])
        if not ok:
            raise ValueError("JPEG encoding failed")
        mask_png = None
        params = dict(query.parameters)  # type: ignore[call-overload]  # zenoh's stub: Parameters.__iter__ -> list
        if str(params.get("mask", "0")) in ("1", "true") and mask is not None:
            ok, png = cv2.imencode(".png", mask.astype(np.uint8) * 255 if mask.dtype == bool else mask)
            mask_png = png.tobytes() if ok else None
        reply = EdgeFrame(site=self.site.site, camera=self.camera, seq=seq, t=t, jpeg=jpeg.tobytes(),
                          mask_png=mask_png, bbox=np.asarray(blobs.bbox, np.float64).reshape(-1, 4),
                          ground_xy=np.nan_to_num(np.asarray(blobs.ground_xy, np.float64)).reshape(-1, 2))
        query.reply(keys.edge_frame(self.site.site, self.camera), encode(reply))

    async def teardown(self) -> None:
        if self.source is not None:
            self.source.close()

    def status_info(self) -> dict[str, float | int | str | None]:
        times = list(self._frame_times)
        fps = (len(times) - 1) / (times[-1] - times[0]) if len(times) > 1 and times[-1] > times[0] else 0.0
        counts = list(self._blob_counts)
        info: dict[str, float | int | str | None] = {
            "camera": self.camera,
            "fps": round(fps, 2),
            "blobs_per_frame": round(float(np.mean(counts)), 2) if counts else 0.0,
            "model": str(self.pipeline.state),
            "flutter_px": self.pipeline.model.flutter_pixels,
            "backlog": len(self.backlog),
            "backlog_bytes": self.backlog.nbytes,
            "backlog_dropped_full": self.backlog.dropped_full,
            "backlog_dropped_old": self.backlog.dropped_old,
        }
        if self.source is not None:
            st = self.source.stats
            info.update(source=str(st.state), frames=st.frames, corrupt_skipped=st.corrupt_skipped,
                        reopens=st.reopen_count, stalled_s=round(st.stalled_s, 1),
                        behind_skipped=st.behind_skipped, behind_s=round(st.behind_s, 2),
                        max_behind_s=round(st.max_behind_s, 2))
        # blobs dropped (a foot above the horizon: no ground point, never sent) or changed
        info.update({f"blobs.{k}": v for k, v in self.pipeline.counts.items()})
        for stage, sec in self.pipeline.timings.items():
            info[f"ms.{stage}"] = round(sec * 1e3, 3)
        return info

    def status_message(self):
        msg = super().status_message()
        if self.state == "ended":
            return msg
        if self.source is not None and self.source.stats.state in ("opening", "stalled"):
            msg.state = f"no frames ({self.source.stats.stalled_s:.0f} s)"
        elif str(self.pipeline.state) in ("training", "calibrating"):
            msg.state = str(self.pipeline.state)
        return msg

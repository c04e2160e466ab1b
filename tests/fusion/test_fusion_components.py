"""The tracker's loop with fake components: what each step is handed, and when."""

from __future__ import annotations

import numpy as np

from darkpath.fusion.association import Associator
from darkpath.fusion.bank import ParticleBank
from darkpath.fusion.initiation import _NO_BIRTHS, Births, Initiator
from darkpath.fusion.params import TrackerParams
from darkpath.fusion.predictor import Predictor
from darkpath.fusion.tracker import Tracker

FRAME = 1.0 / 15.0


class RecordingInitiator(Initiator):
    """Records each frame's leftovers; starts a track from the first leftover it ever sees."""

    def __init__(self) -> None:
        super().__init__()
        self.calls: list[tuple[np.ndarray, np.ndarray]] = []

    def step(self, xy: np.ndarray, t: np.ndarray, marker: np.ndarray) -> Births:
        self.calls.append((xy.copy(), t.copy()))
        if len(self.calls) > 1 or xy.shape[0] == 0:
            return _NO_BIRTHS
        one = np.ones(1)
        return Births(xy[:1], t[:1], np.zeros((1, 2)), one, np.full(1, 2, dtype=np.int64),
                      np.zeros(1), np.ones(1, dtype=np.int64))


class NobodyAssociates(Associator):
    def __init__(self) -> None:
        super().__init__(TrackerParams().gate, TrackerParams().marker)
        self.calls = 0

    def __call__(self, z: np.ndarray, marker: np.ndarray, mean: np.ndarray, vel: np.ndarray,
                 cov: np.ndarray, lag: np.ndarray, belief: np.ndarray | None,
                 zcov: np.ndarray | None = None) -> np.ndarray:
        self.calls += 1
        return np.full(z.shape[0], -1, dtype=np.int64)


class CountingPredictor(Predictor):
    def __init__(self) -> None:
        super().__init__(0.3, TrackerParams().time_slot_s)
        self.times: list[float] = []

    def __call__(self, bank: ParticleBank, t: float) -> np.ndarray:
        self.times.append(t)
        return super().__call__(bank, t)


def _two_cameras(tracker: Tracker, frames: int) -> None:
    for k in range(frames):
        t = k * FRAME
        tracker.push("a", k, t, np.array([[1.0, 1.0]]))
        tracker.push("b", k, t + 0.004, np.array([[1.1, 1.0], [5.0, 5.0]]))
        tracker.cycle(t + 0.004)


def test_each_frame_hands_the_leftovers_of_all_cameras_to_the_initiator_once() -> None:
    init, assoc = RecordingInitiator(), NobodyAssociates()
    tr = Tracker(TrackerParams(), initiator=init, associator=assoc)
    _two_cameras(tr, 6)
    tr.cycle(6 * FRAME + 0.2)  # the last frame ends
    assert len(init.calls) == 6
    assert init.calls[0][0].shape == (3, 2)  # no track yet: everything is left over
    for xy, t in init.calls[1:]:
        assert xy.shape == (3, 2)  # the associator took nothing from the one track
        assert np.ptp(t) < FRAME
    assert assoc.calls == 2 * 5  # two batches per frame once a track exists
    # the track started on the first frame was never updated: the τ rule takes it
    assert tr.counters["tracks_started"] == 1
    assert len(tr.table()) == 1  # not yet: 4 tentative misses are needed
    for k in range(6, 12):
        tr.push("a", k, k * FRAME, np.zeros((0, 2)))
        tr.cycle(k * FRAME + 0.1)
    assert tr.counters["tracks_deleted"] == 1 and len(tr.table()) == 0


def test_two_cameras_4_ms_apart_share_one_prediction_per_frame() -> None:
    pred = CountingPredictor()
    tr = Tracker(TrackerParams(), predictor=pred)
    _two_cameras(tr, 20)
    # one predictor call per slot; once the cameras' periods are learned (two frames), both
    # cameras' batches of a frame are released together and are one slot
    later = [t for t in pred.times if t >= 2 * FRAME - 1e-9]
    assert len(later) == 18
    assert tr.counters["batches_processed"] == 40

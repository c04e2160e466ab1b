from __future__ import annotations

import contextlib

import msgpack
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from darkpath.schemas import keys
from darkpath.schemas.arrays import array_from_wire, array_to_wire
from darkpath.schemas.codec import DecodeError, decode, encode
from darkpath.schemas.models import (
    MESSAGE_TYPES,
    SCHEMA_VERSION,
    Alert,
    BlobBatch,
    EdgeFrame,
    InterceptTarget,
    RobotPose,
    RoleAssignment,
    ScoreSet,
    ServiceStatus,
    TrackQueryReply,
    TrackScore,
    TrackSet,
    VisibilityMapReply,
    VisibilityPointReply,
)

RNG = np.random.default_rng(3)


def blob_batch(n: int = 3) -> BlobBatch:
    return BlobBatch(
        site="arena", camera="cam0", seq=7, t=12.5, image_size=(640, 480),
        ground_xy=RNG.normal(size=(n, 2)), bbox=RNG.uniform(0, 400, (n, 4)),
        foot_px=RNG.uniform(0, 400, (n, 2)), area_px=RNG.uniform(1, 900, n),
        area_m2=RNG.uniform(0, 1, n), marker=RNG.uniform(0, 1, n), state="running",
    )


def track_set(n: int = 4) -> TrackSet:
    return TrackSet(
        site="arena", seq=3, t=1.25, ids=np.arange(n, dtype=np.int64),
        status=np.ones(n, np.uint8), mean=RNG.normal(size=(n, 2)),
        cov=np.tile(np.eye(2), (n, 1, 1)) * 0.1, spread=np.full(n, 0.2),
        velocity=RNG.normal(size=(n, 2)), age=np.arange(n, dtype=float),
        hits=np.arange(n, dtype=np.int64), last_update=np.full(n, 1.2), friendly=np.zeros(n),
    )


EXAMPLES = [
    blob_batch(),
    blob_batch(0),
    track_set(),
    track_set(0),
    track_set(3).model_copy(update={"past": np.array([[0.1, 0, 1.0, 2.0], [0.2, 0, 1.1, 2.0],
                                                        [0.2, 2, 5.0, 5.0]])}),
    TrackQueryReply(tracks=track_set(2), history={0: np.zeros((5, 3))}, particles={1: np.ones((50, 2))}),
    TrackScore(track_id=2, role="intruder", covert_score=0.8, verdict="covert",
               metrics={"sentry": 0.1, "general": None}),
    ScoreSet(site="arena", seq=1, t=3.0, scores=[TrackScore(track_id=1)]),
    Alert(site="arena", t=4.0, track_id=2, state="raised", covert_score=0.9, position=(1.0, 2.0),
          evidence={"sentry": 0.05}),
    InterceptTarget(site="arena", t=4.0, t_target=7.0, track_id=2, x=1.5, y=2.5, covert_score=0.9),
    RoleAssignment(site="arena", track_id=4, role="guard", t=1.0),
    RobotPose(site="arena", t=2.0, x=1.0, y=2.0, yaw=0.5),
    ServiceStatus(site="arena", service="edge", instance="cam0", t=1.0, uptime_s=3.0,
                  rates={"out.blobs": 15.0}, counters={"invalid": 2}, info={"fps": 15.0}),
    EdgeFrame(site="arena", camera="cam0", seq=1, t=0.0, jpeg=b"\xff\xd8jpeg", mask_png=None),
    VisibilityMapReply(site="arena", resolution=0.1, origin=(0.0, 0.0),
                       visibility=np.arange(12, dtype=np.int32).reshape(3, 4), max_value=11),
    VisibilityPointReply(site="arena", x=1.0, y=1.0, value=10, normalized=0.5),
]


def test_every_message_type_has_an_example() -> None:
    assert {type(m) for m in EXAMPLES} == set(MESSAGE_TYPES.values())


@pytest.mark.parametrize("message", EXAMPLES, ids=lambda m: m.kind)
def test_round_trip(message) -> None:
    payload = encode(message)
    assert msgpack.unpackb(payload, strict_map_key=False)["v"] == SCHEMA_VERSION
    back = decode(payload, type(message))
    assert type(back) is type(message)
    for name in type(message).model_fields:
        a, b = getattr(message, name), getattr(back, name)
        if isinstance(a, np.ndarray):
            assert a.dtype == b.dtype and a.shape == b.shape
            np.testing.assert_array_equal(a, b)
        elif isinstance(a, dict) and a and isinstance(next(iter(a.values())), np.ndarray):
            assert a.keys() == b.keys()
            for k in a:
                np.testing.assert_array_equal(a[k], b[k])
        elif isinstance(a, TrackSet):
            np.testing.assert_array_equal(a.mean, b.mean)
        else:
            assert a == b, name


def test_arrays_travel_as_bytes() -> None:
    raw = msgpack.unpackb(encode(blob_batch(2)))
    xy = raw["data"]["ground_xy"]
    assert isinstance(xy["data"], bytes) and xy["shape"] == [2, 2] and xy["dtype"] == "<f8"


def test_array_wire_rejects_inconsistent() -> None:
    good = array_to_wire(np.zeros((2, 3), np.float32))
    assert array_from_wire(good).shape == (2, 3)
    for bad in (
        {**good, "shape": [4, 3]},
        {**good, "dtype": "O"},
        {**good, "dtype": "U4"},
        {**good, "shape": [-1, 6]},
        {**good, "shape": "2x3"},
    ):
        with pytest.raises(ValueError):
            array_from_wire(bad)


def test_wrong_kind_version_and_shapes() -> None:
    payload = encode(blob_batch())
    with pytest.raises(DecodeError, match="expected a 'tracks'"):
        decode(payload, TrackSet)
    body = msgpack.unpackb(payload)
    body["v"] = 99
    with pytest.raises(DecodeError, match="version"):
        decode(msgpack.packb(body))
    body = msgpack.unpackb(payload)
    body["data"]["marker"] = array_to_wire(np.zeros(5))
    with pytest.raises(DecodeError, match="marker"):
        decode(msgpack.packb(body))
    body = msgpack.unpackb(payload)
    body["data"]["ground_xy"] = array_to_wire(np.full((3, 2), np.nan))
    with pytest.raises(DecodeError, match="NaN"):
        decode(msgpack.packb(body))


@settings(max_examples=400, deadline=None)
@given(st.binary(max_size=512))
def test_random_bytes_raise_only_decode_error(data: bytes) -> None:
    with contextlib.suppress(DecodeError):
        decode(data)


msgpack_values = st.recursive(
    st.none() | st.booleans() | st.integers(-(2**63), 2**64 - 1) | st.floats() | st.text(max_size=8)
    | st.binary(max_size=16),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner, max_size=4),
    max_leaves=20,
)


@settings(max_examples=400, deadline=None)
@given(
    st.sampled_from(sorted(MESSAGE_TYPES)),
    st.dictionaries(
        st.sampled_from(["site", "camera", "seq", "t", "ground_xy", "ids", "mean", "tracks",
                         "scores", "image_size", "x", "dtype", "shape", "data"]),
        msgpack_values, max_size=6,
    ),
    st.sampled_from([SCHEMA_VERSION, 0, None]),
)
def test_random_msgpack_raise_only_decode_error(kind: str, data: dict, version) -> None:
    payload = msgpack.packb({"v": version, "kind": kind, "data": data}, use_bin_type=True)
    with contextlib.suppress(DecodeError):
        decode(payload)


def test_keys() -> None:
    assert keys.blobs("arena", "cam0") == "darkpath/arena/edge/cam0/blobs"
    assert keys.camera_of_blobs_key(keys.blobs("arena", "cam0")) == "cam0"
    assert keys.track_id_of_key(keys.track("arena", 12)) == 12
    assert keys.track_id_of_key(keys.tracks("arena")) is None
    assert keys.service_of_key(keys.alive("arena", "edge", "cam1")) == ("edge", "cam1")
    assert keys.ros2dds_topic("/bot1", "goal_pose") == "bot1/goal_pose"
    assert keys.ros2dds_topic("", "/goal_pose") == "goal_pose"
    with pytest.raises(ValueError, match="site"):
        keys.tracks("bad/site")


def test_track_set_past_is_optional_and_validated() -> None:
    """Old messages (no ``past``) still decode; a past of the wrong shape is named."""
    ts = track_set(3)
    body = msgpack.unpackb(encode(ts))
    del body["data"]["past"]
    old = decode(msgpack.packb(body), TrackSet)
    assert old.past.shape == (0, 4) and old.past.dtype == np.float64
    np.testing.assert_array_equal(old.mean, ts.mean)
    body["data"]["past"] = array_to_wire(np.zeros((2, 3)))
    with pytest.raises(DecodeError, match="past"):
        decode(msgpack.packb(body))
    body["data"]["past"] = array_to_wire(np.array([[0.0, 1.0, np.inf, 0.0]]))
    with pytest.raises(DecodeError, match="past"):
        decode(msgpack.packb(body))


def test_select_keeps_the_past_of_the_selected_tracks() -> None:
    past = np.array([[0.1, 0, 1.0, 2.0], [0.1, 1, 3.0, 2.0], [0.2, 1, 3.1, 2.0]])
    ts = TrackSet(**{**track_set(3).model_dump(), "past": past})
    one = ts.select(ts.ids == 1)
    np.testing.assert_array_equal(one.past, past[1:])
    assert len(ts.select(ts.ids == 2).past) == 0


def test_blob_batch_foot_hidden_is_optional_and_round_trips() -> None:
    base = dict(site="s", camera="c", seq=0, t=1.0, image_size=(640, 480),
                ground_xy=np.zeros((2, 2)), bbox=np.zeros((2, 4)), foot_px=np.zeros((2, 2)),
                area_px=np.ones(2), area_m2=np.ones(2), marker=np.zeros(2))
    assert decode(encode(BlobBatch(**base)), BlobBatch).foot_hidden is None
    b = decode(encode(BlobBatch(**base, foot_hidden=np.array([True, False]))), BlobBatch)
    assert b.foot_hidden is not None
    assert b.foot_hidden.dtype == bool and b.foot_hidden.tolist() == [True, False]
    with pytest.raises(ValueError, match="foot_hidden"):
        BlobBatch(**base, foot_hidden=np.array([True]))
    with pytest.raises(ValueError, match="foot_hidden"):
        BlobBatch(**base, foot_hidden=np.array([0.5, 1.0]))


def test_blob_batch_ground_cov_is_optional_and_round_trips() -> None:
    base = dict(site="s", camera="c", seq=0, t=1.0, image_size=(640, 480),
                ground_xy=np.zeros((2, 2)), bbox=np.zeros((2, 4)), foot_px=np.zeros((2, 2)),
                area_px=np.ones(2), area_m2=np.ones(2), marker=np.zeros(2))
    assert decode(encode(BlobBatch(**base)), BlobBatch).ground_cov is None
    R = np.stack([0.04 * np.eye(2), np.array([[1.0, 0.3], [0.3, 0.2]])])
    b = decode(encode(BlobBatch(**base, ground_cov=R)), BlobBatch)
    assert b.ground_cov is not None
    np.testing.assert_array_equal(b.ground_cov, R)
    with pytest.raises(ValueError, match="ground_cov"):
        BlobBatch(**base, ground_cov=R[:1])
    with pytest.raises(ValueError, match="ground_cov"):
        BlobBatch(**base, ground_cov=np.zeros((2, 3)))

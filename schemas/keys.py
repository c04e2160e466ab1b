"""Every Zenoh key expression darkpath uses, built here and nowhere else.

| key | payload |
| --- | --- |
| ``darkpath/<site>/edge/<camera>/blobs`` | BlobBatch, one per frame |
| ``darkpath/<site>/edge/<camera>/frame`` | queryable: EdgeFrame (latest JPEG) |
| ``darkpath/<site>/tracks`` | TrackSet, every fusion cycle |
| ``darkpath/<site>/tracks/**`` | queryable: TrackQueryReply (all, or ``tracks/<id>``) |
| ``darkpath/<site>/scores`` | ScoreSet |
| ``darkpath/<site>/alerts`` | Alert |
| ``darkpath/<site>/intercept`` | InterceptTarget |
| ``darkpath/<site>/roles`` | RoleAssignment (operator overrides) |
| ``darkpath/<site>/robot/pose`` | RobotPose (from the bridge) |
| ``darkpath/<site>/map/visibility`` | queryable: VisibilityMapReply / VisibilityPointReply |
| ``darkpath/<site>/status/<service>/<id>`` | ServiceStatus |
| ``darkpath/<site>/alive/<service>/<id>`` | liveliness token |
"""

from __future__ import annotations

import re

ROOT = "darkpath"
_NAME = re.compile(r"^[A-Za-z0-9_\-]+$")


class KeyNameError(ValueError):
    """A name that cannot be a single key chunk."""


def check_name(name: str, what: str = "name") -> str:
    """A site, camera, service or id must be one key chunk: letters, digits, '_' or '-'."""
    if not isinstance(name, str) or not _NAME.match(name):
        raise KeyNameError(f"{what} {name!r} must match [A-Za-z0-9_-]+ (it becomes a Zenoh key chunk)")
    return name


def site_root(site: str) -> str:
    return f"{ROOT}/{check_name(site, 'site')}"


def blobs(site: str, camera: str) -> str:
    return f"{site_root(site)}/edge/{check_name(camera, 'camera')}/blobs"


def all_blobs(site: str) -> str:
    return f"{site_root(site)}/edge/*/blobs"


def edge_frame(site: str, camera: str) -> str:
    return f"{site_root(site)}/edge/{check_name(camera, 'camera')}/frame"


def camera_of_blobs_key(key: str) -> str | None:
    """The camera chunk of a blobs key, or None when the key is not one."""
    parts = str(key).split("/")
    if len(parts) == 5 and parts[0] == ROOT and parts[2] == "edge" and parts[4] == "blobs":
        return parts[3]
    return None


def tracks(site: str) -> str:
    return f"{site_root(site)}/tracks"


def tracks_query(site: str) -> str:
    return f"{site_root(site)}/tracks/**"


def track(site: str, track_id: int) -> str:
    return f"{site_root(site)}/tracks/{int(track_id)}"


def track_id_of_key(key: str) -> int | None:
    """The id in ``darkpath/<site>/tracks/<id>``; None for the whole set or ``**``."""
    parts = str(key).split("/")
    if len(parts) == 4 and parts[2] == "tracks" and parts[3].isdigit():
        return int(parts[3])
    return None


def scores(site: str) -> str:
    return f"{site_root(site)}/scores"


def alerts(site: str) -> str:
    return f"{site_root(site)}/alerts"


def intercept(site: str) -> str:
    return f"{site_root(site)}/intercept"


def roles(site: str) -> str:
    return f"{site_root(site)}/roles"


def robot_pose(site: str) -> str:
    return f"{site_root(site)}/robot/pose"


def visibility_map(site: str) -> str:
    return f"{site_root(site)}/map/visibility"


def status(site: str, service: str, instance: str) -> str:
    return f"{site_root(site)}/status/{check_name(service, 'service')}/{check_name(instance, 'id')}"


def all_status(site: str) -> str:
    return f"{site_root(site)}/status/**"


def alive(site: str, service: str, instance: str) -> str:
    return f"{site_root(site)}/alive/{check_name(service, 'service')}/{check_name(instance, 'id')}"


def all_alive(site: str) -> str:
    return f"{site_root(site)}/alive/**"


def service_of_key(key: str) -> tuple[str, str] | None:
    """(service, id) of a status or alive key."""
    parts = str(key).split("/")
    if len(parts) == 5 and parts[0] == ROOT and parts[2] in ("status", "alive"):
        return parts[3], parts[4]
    return None


def ros2dds_topic(namespace: str, topic: str) -> str:
    """The key zenoh-bridge-ros2dds maps a ROS topic to (``/bot1`` + ``goal_pose`` ->
    ``bot1/goal_pose``)."""
    ns = namespace.strip("/")
    t = topic.strip("/")
    return f"{ns}/{t}" if ns else t


def rmw_zenoh_topic(domain_id: int, namespace: str, topic: str, type_name: str, type_hash: str) -> str:
    """The rmw_zenoh key form: ``<domain>/<topic>/<pkg>::msg::dds_::<Type>_/<hash>``."""
    pkg, _, name = type_name.partition("/msg/")
    return f"{int(domain_id)}/{ros2dds_topic(namespace, topic)}/{pkg}::msg::dds_::{name}_/{type_hash}"

"""The router's access control for a site: what each identity may read and write.

Identities are the common names of the site's certificates (bus/credentials.py); everything
not allowed here is denied. ``read`` lets a subject subscribe to and query keys (and receive
them); ``write`` lets it publish, hold liveliness tokens and answer queries on keys.
"""

from __future__ import annotations

from typing import Any

from darkpath.bridge.cdr import POSE_STAMPED_RIHS01, POSE_STAMPED_TYPE
from darkpath.bus.credentials import camera_identity
from darkpath.schemas import keys
from darkpath.schemas.config import SiteConfig

READ_IN = ["declare_subscriber", "query", "declare_liveliness_subscriber", "liveliness_query"]
READ_OUT = ["put", "delete", "reply", "liveliness_token"]
WRITE_IN = ["put", "delete", "declare_queryable", "reply", "liveliness_token"]
WRITE_OUT = ["query", "liveliness_query", "declare_liveliness_subscriber"]
# a publisher sends only where it has heard of a matching subscriber: every identity may hear
# of every declaration (it learns that someone listens, never what is said)
INTEREST_OUT = ["declare_subscriber", "declare_queryable", "declare_liveliness_subscriber"]


def _service_keys(site: str, service: str) -> list[str]:
    root = keys.site_root(site)
    return [f"{root}/status/{service}/**", f"{root}/alive/{service}/**"]


Grants = dict[str, dict[str, list[str]]]


def grants(site: str, cameras: list[str], goal_keys: list[str], pose_key: str | None) -> Grants:
    """identity -> {"read": key exprs, "write": key exprs}."""
    root = keys.site_root(site)
    everything = [f"{root}/**"]
    viewable = [keys.tracks(site), keys.tracks_query(site), keys.scores(site), keys.alerts(site),
                keys.visibility_map(site), keys.robot_pose(site), keys.all_status(site),
                keys.all_alive(site)]
    core_out = [keys.tracks(site), keys.tracks_query(site), keys.scores(site), keys.alerts(site),
                keys.intercept(site), keys.visibility_map(site),
                *_service_keys(site, "fusion"), *_service_keys(site, "scorer")]
    robot_keys = [pose_key] if pose_key else []
    g: Grants = {
        "core": {"read": [keys.all_blobs(site), keys.tracks(site), keys.tracks_query(site),
                          keys.roles(site), keys.robot_pose(site)],
                 "write": core_out},
        "bridge": {"read": [keys.intercept(site), *robot_keys],
                   "write": [*goal_keys, keys.robot_pose(site), *_service_keys(site, "bridge")]},
        "robot": {"read": goal_keys, "write": robot_keys},
        "operator": {"read": [*everything, *goal_keys, *robot_keys],
                     "write": [keys.roles(site)]},
        "viewer": {"read": viewable, "write": []},
    }
    for cam in cameras:
        g[camera_identity(cam)] = {
            "read": [],
            "write": [keys.blobs(site, cam), keys.edge_frame(site, cam),
                      keys.status(site, "edge", cam), keys.alive(site, "edge", cam)],
        }
    return g


def access_control(grants_by_identity: Grants) -> dict[str, Any]:
    """Zenoh's ``access_control`` section: deny by default, each identity its own rules."""
    rules: list[dict[str, Any]] = []
    subjects: list[dict[str, Any]] = []
    policies: list[dict[str, Any]] = []
    for ident, g in grants_by_identity.items():
        ids: list[str] = []
        for what, ins, outs in (("read", READ_IN, READ_OUT), ("write", WRITE_IN, WRITE_OUT)):
            if not g[what]:
                continue
            for flow, messages in (("ingress", ins), ("egress", outs)):
                rid = f"{ident}-{what}-{flow}"
                rules.append({"id": rid, "messages": messages, "flows": [flow],
                              "permission": "allow", "key_exprs": g[what]})
                ids.append(rid)
        rid = f"{ident}-interest"
        rules.append({"id": rid, "messages": INTEREST_OUT, "flows": ["egress"], "permission": "allow",
                      "key_exprs": ["**"]})
        ids.append(rid)
        subjects.append({"id": ident, "cert_common_names": [ident]})
        policies.append({"rules": ids, "subjects": [ident]})
    return {"enabled": True, "default_permission": "deny", "rules": rules, "subjects": subjects,
            "policies": policies}


def site_access_control(site: SiteConfig) -> dict[str, Any]:
    """The access control of a site's router, from its cameras and robot settings."""
    r = site.robot
    goal_keys = [keys.ros2dds_topic(r.namespace, r.goal_topic)]
    if r.rmw_zenoh:
        goal_keys.append(keys.rmw_zenoh_topic(r.domain_id, r.namespace, r.goal_topic,
                                              POSE_STAMPED_TYPE, POSE_STAMPED_RIHS01))
    return access_control(grants(site.site, list(site.cameras), goal_keys, r.pose_key))

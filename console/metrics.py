"""Prometheus text exposition (format 0.0.4) of the services' ServiceStatus messages."""

from __future__ import annotations

import re
from collections.abc import Iterable

from darkpath.schemas.models import ServiceStatus

_BAD = re.compile(r"[^a-zA-Z0-9_]")


def _name(s: str) -> str:
    return _BAD.sub("_", s)


def _label(s: str) -> str:
    return s.replace("\\", "\\\\").replace("\n", "\\n").replace('"', '\\"')


def prometheus_text(statuses: Iterable[tuple[ServiceStatus, bool]]) -> str:
    """One gauge family per quantity, labelled by site, service and instance: uptime, up,
    per-key message rates, counters (drops, invalid, ...) and the numeric ``info`` fields
    (latency, cycle time, tracks, alerts...)."""
    families: dict[str, tuple[str, str, list[str]]] = {}

    def add(metric: str, kind: str, help_: str, labels: dict[str, str], value: float) -> None:
        fam = families.setdefault(metric, (kind, help_, []))
        lab = ",".join(f'{k}="{_label(v)}"' for k, v in labels.items())
        fam[2].append(f"{metric}{{{lab}}} {float(value):.6g}")

    for st, alive in statuses:
        base = {"site": st.site, "service": st.service, "instance": st.instance}
        add("darkpath_up", "gauge", "1 while the service's liveliness token is present", base,
            1.0 if alive else 0.0)
        add("darkpath_uptime_seconds", "gauge", "seconds since the service started", base, st.uptime_s)
        for key, rate in st.rates.items():
            add("darkpath_rate_per_second", "gauge", "messages or events per second, by key",
                {**base, "key": key}, rate)
        for key, n in st.counters.items():
            add("darkpath_count_total", "counter", "messages or events since start, by key",
                {**base, "key": key}, n)
        for key, v in st.info.items():
            if isinstance(v, (int, float)) and not isinstance(v, bool):
                add(f"darkpath_{_name(st.service)}_{_name(key)}", "gauge", f"{st.service} status field {key}",
                    base, v)
    lines: list[str] = []
    for metric, (kind, help_, samples) in families.items():
        lines += [f"# HELP {metric} {help_}", f"# TYPE {metric} {kind}", *samples]
    return "\n".join(lines) + "\n"

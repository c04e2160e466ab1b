"""`darkpath map image|shapes ...`: make a site's ROS map_server map (console/sitemap.py).

image PLAN --point1 U,V --point2 U,V --distance M --out maps/site.yaml
    a floor plan: the scale from two marked pixels M metres apart; darker than
    --occupied-below is an obstacle, lighter than --free-above is free, between is unknown.
shapes SHAPES.yaml --out maps/site.yaml
    resolution, extent and polygons / lines / circles / walls in metres.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from darkpath.common import CommandError


def _pair(text: str) -> tuple[float, float]:
    try:
        a, b = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected two numbers as U,V, got {text!r}") from None
    return a, b


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("map", help="make a ROS map_server map from a floor-plan image or polygons")
    msub = p.add_subparsers(dest="map_from", required=True)
    pi = msub.add_parser("image", help="from a floor-plan image and two marked points")
    pi.add_argument("plan", type=Path)
    pi.add_argument("--point1", type=_pair, required=True, help="pixel U,V of the first marked point")
    pi.add_argument("--point2", type=_pair, required=True, help="pixel U,V of the second marked point")
    pi.add_argument("--distance", type=float, required=True, help="metres between the two points")
    pi.add_argument("--origin-pixel", type=_pair, default=None,
                    help="pixel U,V of the site frame's (0, 0) (default: the plan's lower-left corner)")
    pi.add_argument("--resolution", type=float, default=None, help="metres per cell (default: the plan's)")
    pi.add_argument("--occupied-below", type=int, default=100, help="grey level below which is an obstacle")
    pi.add_argument("--free-above", type=int, default=200, help="grey level above which is free")
    pi.add_argument("--out", type=Path, required=True, help="map YAML to write (a PGM beside it)")
    ps = msub.add_parser("shapes", help="from a YAML of polygons, lines, circles and walls")
    ps.add_argument("shapes", type=Path)
    ps.add_argument("--out", type=Path, required=True, help="map YAML to write (a PGM beside it)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import yaml

    from darkpath.console.sitemap import from_plan, from_shapes, read_plan, unknown_rule, write_map
    from darkpath.scorer.grid import MapError

    try:
        if args.map_from == "image":
            gray, alpha = read_plan(args.plan)
            m = from_plan(gray, alpha, args.point1, args.point2, args.distance, args.occupied_below,
                          args.free_above, args.origin_pixel, args.resolution)
        else:
            if not args.shapes.is_file():
                raise MapError(f"{args.shapes}: shapes file not found")
            try:
                doc = yaml.safe_load(args.shapes.read_text())
            except yaml.YAMLError as exc:
                raise MapError(f"{args.shapes}: not valid YAML: {exc}") from None
            m = from_shapes(doc, args.shapes)
        out = write_map(m, args.out)
    except MapError as exc:
        raise CommandError(str(exc)) from None
    rows, cols = m.cells.shape
    c = m.counts()
    print(f"wrote {out} and {out.with_suffix('.pgm').name}: {cols}x{rows} cells of {m.resolution:.4g} m "
          f"({cols * m.resolution:.1f} x {rows * m.resolution:.1f} m), "
          f"origin ({m.origin[0]:.2f}, {m.origin[1]:.2f})")
    print(f"  free {c['free']}, occupied {c['occupied']}, unknown {c['unknown']}")
    print(f"  unknown -> obstacle: {unknown_rule(m)}")
    print(f"  use it with `map: {{path: {out}}}` in the site file")
    return 0

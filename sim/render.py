"""Rendering one camera: a precomputed static background and depth map, people drawn per frame.

Static part (once per site and camera): every raw pixel is turned into a world ray through the
lens model (camera.pixel_rays) and ray-cast against the floor and the boxes. The floor is a
procedural concrete-and-tile texture with painted calibration markers and contact shadows at
the foot of every box; box faces are shaded by their normal; the lens vignettes. The depth map
keeps, per pixel, the distance to the nearest box (inf where the floor is seen).

Per frame: soft floor shadows (multiplying floor pixels by a factor in [0.8, 1.0]), then the
actors back to front (painter's order by distance to the camera); a body pixel is drawn only
where the body is nearer than the box depth at that pixel, so boxes occlude people behind them.
Then a global illumination gain (slow drift, occasional flicker) and sensor noise from a
precomputed bank.

Ground-truth visibility rule (truth_camera.csv ``visible``): an actor is visible in a camera
when its foot pixel (the projection of its ground point) lies inside the image, no box covers
that foot pixel, and at least half of its body's silhouette pixels were drawn.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from darkpath.sim.body import PART_POINTS, Appearance, body_parts, shadow_outline
from darkpath.sim.camera import Camera
from darkpath.sim.geometry import Box, ray_boxes

__all__ = ["FLOOR_GREY", "CameraRenderer", "FrameTruth", "Tape", "floor_texture"]

TEX_RES = 0.01  # metres per floor-texture pixel
FLOOR_GREY = (118, 124, 128)  # BGR of clothing that matches the floor as the cameras see it
VISIBLE_FRACTION = 0.5
NOISE_OFFSET = 10


@dataclass(frozen=True)
class Tape:
    """A fluttering distractor: tape hung between posts at ``a`` and ``b`` (world x, y, z)."""

    a: tuple[float, float, float]
    b: tuple[float, float, float]
    pieces: int = 14
    drop_m: float = 0.25  # how far each piece hangs below the line
    swing_m: float = 0.12  # how far the wind swings it
    seed: int = 0


@dataclass
class FrameTruth:
    foot: np.ndarray  # (n, 2) raw pixel of each actor's ground point
    bbox: np.ndarray  # (n, 4) x0, y0, x1, y1 of the whole (unoccluded) silhouette, clipped
    visible: np.ndarray  # (n,) bool, rule in the module docstring
    drawn_fraction: np.ndarray  # (n,) fraction of silhouette pixels drawn


def floor_texture(extent: tuple[float, float, float, float], boxes: list[Box],
                  markers: np.ndarray, seed: int = 0, tex_res: float = TEX_RES) -> np.ndarray:
    """BGR uint8 floor image over ``extent`` (row 0 at the lowest y), TEX_RES m per pixel."""
    rng = np.random.default_rng(seed)
    x0, x1, y0, y1 = extent
    w, h = round((x1 - x0) / tex_res), round((y1 - y0) / tex_res)
    base = np.array([128, 134, 138], float)
    low = cv2.resize(rng.normal(0, 1, (max(h // 60, 2), max(w // 60, 2))).astype(np.float32),
                     (w, h), interpolation=cv2.INTER_CUBIC)
    mid = cv2.resize(rng.normal(0, 1, (max(h // 8, 2), max(w // 8, 2))).astype(np.float32),
                     (w, h), interpolation=cv2.INTER_LINEAR)
    grain = rng.normal(0, 1, (h, w)).astype(np.float32)
    lum = 1 + 0.06 * low + 0.03 * mid + 0.025 * grain
    img = lum[..., None] * base[None, None]
    tile = round(0.6 / tex_res)
    lines: np.ndarray = np.zeros((h, w), np.float32)
    lines[::tile, :] = 1
    lines[:, ::tile] = 1
    lines = cv2.GaussianBlur(cv2.dilate(lines, np.ones((2, 2))), (0, 0), 1.0)
    img *= (1 - 0.18 * lines)[..., None]
    # contact shadows around the foot of every box
    foot = np.zeros((h, w), np.uint8)
    for b in boxes:
        poly = (b.polygon() - [x0, y0]) / tex_res
        cv2.fillPoly(foot, [np.round(poly).astype(np.int32)], 1)
    d = cv2.distanceTransform(1 - foot, cv2.DIST_L2, 5) * tex_res
    img *= (1 - 0.25 * np.exp(-d / 0.12))[..., None]
    # painted markers: white tape crosses, 0.5 m across, 4 cm tape
    arm, tape = round(0.25 / tex_res), max(round(0.02 / tex_res), 1)
    for mx, my in markers:
        cx, cy = (mx - x0) / tex_res, (my - y0) / tex_res
        c = (round(cx), round(cy))
        col = (235.0, 238.0, 240.0)
        cv2.rectangle(img, (c[0] - arm, c[1] - tape), (c[0] + arm, c[1] + tape), col, -1)
        cv2.rectangle(img, (c[0] - tape, c[1] - arm), (c[0] + tape, c[1] + arm), col, -1)
    return np.clip(img, 0, 255).astype(np.uint8)


class CameraRenderer:
    """Renders one camera of one site. Build once; ``render`` per frame."""

    def __init__(self, cam: Camera, boxes: list[Box], texture: np.ndarray,
                 extent: tuple[float, float, float, float], seed: int = 0,
                 noise_sigma: float = 2.2, noise_bank: int = 12) -> None:
        self.cam = cam
        self.boxes = boxes
        w, h = cam.image_size
        self.shape = (h, w)
        rng = np.random.default_rng(seed)
        self.bg, self.depth, self.floor = self._static(texture, extent, rng)
        self.floor_u8 = self.floor.astype(np.uint8)
        # noise stored offset by +NOISE_OFFSET as uint8, so adding it is a saturating uint8 add
        self.noise = [
            np.clip(cv2.GaussianBlur(rng.normal(0, noise_sigma, (h, w, 3)).astype(np.float32),
                                     (0, 0), 0.5).round() + NOISE_OFFSET, 0, 2 * NOISE_OFFSET)
            .astype(np.uint8) for _ in range(noise_bank)
        ]

    # ----------------------------------------------------------------- static background
    def _static(self, texture: np.ndarray, extent: tuple, rng: np.random.Generator):
        h, w = self.shape
        cam = self.cam
        vv, uu = np.mgrid[0:h, 0:w]
        uv = np.stack([uu.ravel(), vv.ravel()], -1).astype(float)
        xn = cam.undistort_normalised(uv)
        inside = np.hypot(xn[:, 0], xn[:, 1]) < cam.r_max * 0.999
        rays = cam.normalised_to_rays(xn)
        t_box, i_box, face = ray_boxes(cam.position, rays, self.boxes)
        with np.errstate(divide="ignore"):
            t_floor = np.where(rays[:, 2] < -1e-9, -cam.position[2] / rays[:, 2], np.inf)
        floor = (t_floor < t_box) & inside
        img = np.zeros((h * w, 3), np.float32)
        # floor: sample the texture at the hit point
        hit = cam.position + rays * np.where(np.isfinite(t_floor), t_floor, 0)[:, None]
        x0, _, y0, _ = extent
        mx = ((hit[:, 0] - x0) / TEX_RES - 0.5).astype(np.float32).reshape(h, w)
        my = ((hit[:, 1] - y0) / TEX_RES - 0.5).astype(np.float32).reshape(h, w)
        # supersample the texture a little (it is much finer than a pixel far away)
        tex = cv2.GaussianBlur(texture, (0, 0), 1.2)
        floor_img = cv2.remap(tex, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
        img[floor] = floor_img.reshape(-1, 3)[floor].astype(np.float32)
        # boxes: flat colour shaded by face, a little mottling
        shade = np.array([0.72, 0.86, 0.8, 0.66, 1.0], np.float32)
        boxed = np.isfinite(t_box) & ~floor & inside
        cols = np.array([b.color for b in self.boxes], np.float32)
        mott = 1 + 0.03 * rng.normal(0, 1, h * w).astype(np.float32)
        if boxed.any():
            img[boxed] = cols[i_box[boxed]] * (shade[face[boxed]] * mott[boxed])[:, None]
            # darker edges where the box face changes (outline of each box)
            lab = np.where(boxed, i_box * 5 + face, -1).reshape(h, w).astype(np.float32)
            edge = (cv2.morphologyEx(lab, cv2.MORPH_GRADIENT, np.ones((3, 3))) > 0).ravel()
            img[edge & boxed] *= 0.8
        ceiling = inside & ~floor & ~boxed
        img[ceiling] = (205.0, 210.0, 212.0)
        # vignetting (cos^3 of the angle off axis), then the optics blur
        ang = np.arctan(np.hypot(xn[:, 0], xn[:, 1]))
        img *= (np.cos(ang) ** 1.5)[:, None].astype(np.float32) * 0.85 + 0.15
        img[~inside] = 0
        bg = cv2.GaussianBlur(img.reshape(h, w, 3), (0, 0), 0.7)
        depth = np.where(boxed, t_box, np.inf).reshape(h, w).astype(np.float32)
        return np.clip(bg, 0, 255).astype(np.uint8), depth, floor.reshape(h, w)

    # ----------------------------------------------------------------- per frame
    def render(self, states: np.ndarray, apps: list[Appearance], *, gain: float = 1.0,
               noise_index: int = 0, tape: Tape | None = None, frame: int = 0
               ) -> tuple[np.ndarray, FrameTruth]:
        """states (n, 7): x, y, heading, crouched (0/1), gait phase (rad), stride (m), shadow
        factor (0.8-1.0); ``tape``: a fluttering distractor, drawn as at ``frame``. Returns the
        raw BGR frame and per-actor truth."""
        cam = self.cam
        h, w = self.shape
        n = len(states)
        img = self.bg.copy()
        if tape is not None:
            self._tape(img, tape, frame)
        foot = np.zeros((n, 2))
        bbox = np.zeros((n, 4))
        visible = np.zeros(n, bool)
        frac = np.zeros(n)
        if n:
            clouds, centres, colours, owner = [], [], [], []
            shadows = []
            for i, (x, y, hd, cr, gait, stride, _) in enumerate(states):
                pts, ctr, cols = body_parts(apps[i], bool(cr), gait, stride)
                c, s = np.cos(hd), np.sin(hd)
                rot = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
                off = np.array([x, y, 0.0])
                clouds.append(pts @ rot.T + off)
                centres.append(ctr @ rot.T + off)
                colours.append(cols)
                owner.append(np.full(len(pts), i))
                so = shadow_outline(bool(cr), apps[i].kind == "robot") @ rot[:2, :2].T + [x, y]
                shadows.append(so)
            cloud = np.concatenate(clouds)
            centre = np.concatenate(centres)
            colour = np.concatenate(colours)
            own = np.concatenate(owner)
            p = len(cloud)
            ground = np.concatenate([states[:, :2], np.zeros((n, 1))], 1)
            sh = np.concatenate(shadows)
            allpts = np.concatenate([cloud.reshape(-1, 3), ground,
                                     np.concatenate([sh, np.zeros((len(sh), 1))], 1)])
            uv, valid = cam.project(allpts)
            cuv = uv[: p * PART_POINTS].reshape(p, PART_POINTS, 2)
            cval = valid[: p * PART_POINTS].reshape(p, PART_POINTS).all(1)
            foot = uv[p * PART_POINTS: p * PART_POINTS + n]
            fval = valid[p * PART_POINTS: p * PART_POINTS + n]
            suv = uv[p * PART_POINTS + n:].reshape(n, 16, 2)
            sval = np.asarray(valid[p * PART_POINTS + n:].reshape(n, 16).all(1))  # (n,) bool
            for i in range(n):
                if sval[i]:
                    self._shadow(img, suv[i], float(states[i, 6]))
            part_depth = np.linalg.norm(centre - cam.position, axis=1)
            actor_depth = np.array([part_depth[own == i].min() for i in range(n)])
            for i in np.argsort(-actor_depth):
                sel = np.nonzero((own == i) & cval)[0]
                if len(sel) == 0:
                    continue
                sel = sel[np.argsort(-part_depth[sel])]
                box, drawn, total = self._person(img, cuv[sel], part_depth[sel], colour[sel])
                bbox[i] = box
                frac[i] = drawn / total if total else 0.0
            foot = np.where(np.isfinite(foot), foot, -1.0)
            fin = fval & cam.in_image(foot)
            fi = np.round(np.clip(foot, [0, 0], [w - 1, h - 1])).astype(int)  # a far point overflows int
            foot_dist = np.linalg.norm(ground - cam.position, axis=1)
            foot_clear = self.depth[fi[:, 1], fi[:, 0]] > foot_dist - 0.05
            visible = fin & foot_clear & (frac >= VISIBLE_FRACTION)
        img = cv2.add(img, self.noise[noise_index % len(self.noise)])
        img = cv2.convertScaleAbs(img, alpha=gain, beta=-NOISE_OFFSET * gain)
        return img, FrameTruth(foot, bbox, visible, frac)

    def _tape(self, img: np.ndarray, tape: Tape, frame: int) -> None:
        """Barrier tape between two posts: short red and white pieces hanging from the line,
        each swinging in the wind (its own phase), drawn where no box is nearer."""
        rng = np.random.default_rng(tape.seed * 100003 + frame)
        p0, p1 = np.asarray(tape.a, float), np.asarray(tape.b, float)
        k = tape.pieces
        s = (np.arange(k) + 0.5) / k
        top = p0[None] + s[:, None] * (p1 - p0)[None]
        side = (p1 - p0) / max(np.linalg.norm(p1 - p0), 1e-9) * (0.45 / k * np.linalg.norm(p1 - p0))
        swing = tape.swing_m * np.sin(0.9 * frame + 2.1 * np.arange(k)) + rng.normal(0, 0.02, k)
        normal = np.cross(p1 - p0, [0.0, 0.0, 1.0])
        normal = normal / max(np.linalg.norm(normal), 1e-9)
        bottom = top + np.array([0.0, 0.0, -tape.drop_m]) + swing[:, None] * normal[None]
        quads = np.stack([top - side, top + side, bottom + side, bottom - side], 1)
        uv, ok = self.cam.project(quads.reshape(-1, 3))
        uv, ok = uv.reshape(k, 4, 2), np.asarray(ok.reshape(k, 4).all(1))
        dist = np.linalg.norm(top - self.cam.position, axis=1)
        h, w = self.shape
        for i in np.flatnonzero(ok):
            poly = np.round(uv[i]).astype(np.int32)
            if not ((poly[:, 0] >= 0) & (poly[:, 0] < w) & (poly[:, 1] >= 0)
                    & (poly[:, 1] < h)).all():
                continue
            piece = np.zeros((h, w), np.uint8)
            cv2.fillConvexPoly(piece, poly, 1)
            show = (piece > 0) & (self.depth > dist[i])
            img[show] = (40, 40, 210) if i % 2 else (225, 225, 225)

    def _shadow(self, img: np.ndarray, outline: np.ndarray, factor: float) -> None:
        h, w = self.shape
        pad = 6
        lo = np.floor(outline.min(0)).astype(int) - pad
        hi = np.ceil(outline.max(0)).astype(int) + pad
        lo = np.maximum(lo, 0)
        hi = np.minimum(hi, [w - 1, h - 1])
        if (hi <= lo).any():
            return
        pw, ph = hi - lo + 1
        mask = np.zeros((ph, pw), np.float32)
        cv2.fillConvexPoly(mask, np.round(outline - lo).astype(np.int32), 1.0)
        size = float(np.ptp(outline, axis=0).max())
        mask = cv2.GaussianBlur(mask, (0, 0), max(1.0, 0.18 * size))
        mask *= self.floor[lo[1]: hi[1] + 1, lo[0]: hi[0] + 1]
        roi = img[lo[1]: hi[1] + 1, lo[0]: hi[0] + 1]
        mult = 1.0 - (1.0 - factor) * mask
        roi[:] = np.clip(roi * mult[..., None], 0, 255).astype(np.uint8)

    def _person(self, img: np.ndarray, parts_uv: np.ndarray, depth: np.ndarray,
                colours: np.ndarray) -> tuple[np.ndarray, int, int]:
        """Draw one actor's parts (already back to front). Returns its silhouette bbox, the
        number of its pixels drawn and the number of its silhouette pixels."""
        h, w = self.shape
        allp = parts_uv.reshape(-1, 2)
        lo_f = allp.min(0)
        hi_f = allp.max(0)
        box = np.array([*np.clip(lo_f, 0, [w - 1, h - 1]), *np.clip(hi_f, 0, [w - 1, h - 1])])
        lo = np.maximum(np.floor(lo_f).astype(int) - 1, 0)
        hi = np.minimum(np.ceil(hi_f).astype(int) + 1, [w - 1, h - 1])
        if (hi <= lo).any():
            return box, 0, 0
        pw, ph = hi - lo + 1
        col = np.zeros((ph, pw, 3), np.uint8)
        dep = np.full((ph, pw), np.inf, np.float32)
        for k in range(len(parts_uv)):
            hull = cv2.convexHull(np.round(parts_uv[k] - lo).astype(np.int32))
            # a touch of shading: parts lit from above, lower parts a little darker
            cv2.fillConvexPoly(col, hull, tuple(float(c) for c in colours[k]))
            cv2.fillConvexPoly(dep, hull, float(depth[k]))
        body = np.isfinite(dep)
        total = int(body.sum())
        show = body & (dep < self.depth[lo[1]: hi[1] + 1, lo[0]: hi[0] + 1])
        drawn = int(show.sum())
        if drawn:
            roi = img[lo[1]: hi[1] + 1, lo[0]: hi[0] + 1]
            roi[show] = col[show]
            # soften the silhouette edge as optics would
            y0, x0 = max(lo[1] - 1, 0), max(lo[0] - 1, 0)
            y1, x1 = min(hi[1] + 2, h), min(hi[0] + 2, w)
            img[y0:y1, x0:x1] = cv2.GaussianBlur(img[y0:y1, x0:x1], (3, 3), 0.6)
        return box, drawn, total

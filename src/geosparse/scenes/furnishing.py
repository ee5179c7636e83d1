"""Furniture for a room: tables, chairs, cabinets, shelves, sofas, lamps, bins, balls, columns,
glass partitions and pictures, placed where the camera sees them without overlapping."""

from __future__ import annotations

import math

import numpy as np

from .appearance import fabric, paint, pick_material, surface_texture
from .primitives import Cylinder, Sphere, slab
from .surfaces import DARK, GLASS, LABEL_IDS, MATTE, METAL
from .textures import Texture
from .transforms import yaw_matrix

__all__ = ["furnish"]


def _table(rng, x, y, yaw) -> list:
    w, d = rng.uniform(0.8, 1.6), rng.uniform(0.6, 0.95)
    height, thick = rng.uniform(0.7, 0.78), rng.uniform(0.03, 0.05)
    top_mat = pick_material(rng, p_dark=0.15, p_metal=0.05, p_glass=0.2)
    label = LABEL_IDS["table"]
    prims = [
        slab([x, y, height - thick / 2], [w, d, thick], yaw, label, top_mat, surface_texture(rng, top_mat))
    ]
    leg_mat = METAL if rng.random() < 0.4 else (DARK if top_mat == DARK else MATTE)
    leg_tex = surface_texture(rng, leg_mat)
    rot = yaw_matrix(yaw)
    for sx in (-1, 1):
        for sy in (-1, 1):
            off = rot @ np.array([sx * (w / 2 - 0.06), sy * (d / 2 - 0.06), 0.0])
            prims.append(
                slab(
                    [x + off[0], y + off[1], (height - thick) / 2],
                    [0.05, 0.05, height - thick],
                    yaw,
                    label,
                    leg_mat,
                    leg_tex,
                )
            )
    for _ in range(int(rng.integers(0, 3))):
        off = rot @ np.array([rng.uniform(-0.35, 0.35) * w, rng.uniform(-0.3, 0.3) * d, 0.0])
        px, py = x + off[0], y + off[1]
        kind = rng.choice(["vase", "monitor", "ball", "box"])
        if kind == "vase":
            mat = GLASS if rng.random() < 0.6 else METAL
            prims.append(
                Cylinder(
                    np.array([px, py, height]),
                    rng.uniform(0.04, 0.09),
                    rng.uniform(0.15, 0.35),
                    LABEL_IDS["object"],
                    mat,
                    surface_texture(rng, mat),
                )
            )
        elif kind == "monitor":
            mw, mh = rng.uniform(0.4, 0.65), rng.uniform(0.28, 0.42)
            prims.append(
                slab(
                    [px, py, height + 0.1 + mh / 2],
                    [mw, 0.03, mh],
                    yaw,
                    LABEL_IDS["monitor"],
                    DARK,
                    Texture("solid", (0.02, 0.02, 0.025)),
                )
            )
            prims.append(
                slab(
                    [px, py, height + 0.05],
                    [0.04, 0.04, 0.1],
                    yaw,
                    LABEL_IDS["monitor"],
                    DARK,
                    Texture("solid", (0.05, 0.05, 0.05)),
                )
            )
        elif kind == "ball":
            r = rng.uniform(0.06, 0.12)
            mat = pick_material(rng, 0.2, 0.3)
            prims.append(
                Sphere(np.array([px, py, height + r]), r, LABEL_IDS["object"], mat, surface_texture(rng, mat))
            )
        else:
            s = rng.uniform(0.1, 0.3, 3)
            prims.append(
                slab(
                    [px, py, height + s[2] / 2],
                    s,
                    yaw + rng.uniform(-0.5, 0.5),
                    LABEL_IDS["object"],
                    MATTE,
                    Texture(
                        "noise",
                        tuple(rng.uniform(0.2, 0.9, 3)),
                        tuple(rng.uniform(0.2, 0.9, 3)),
                        0.05,
                        seed=int(rng.integers(1 << 30)),
                    ),
                )
            )
    return prims


def _chair(rng, x, y, yaw) -> list:
    s, seat_h = rng.uniform(0.4, 0.5), rng.uniform(0.42, 0.48)
    mat = pick_material(rng, 0.3, 0.15)
    tex = surface_texture(rng, mat)
    label = LABEL_IDS["chair"]
    rot = yaw_matrix(yaw)
    prims = [slab([x, y, seat_h], [s, s, 0.04], yaw, label, mat, tex)]
    back = rot @ np.array([0.0, -s / 2 + 0.02, 0.0])
    prims.append(slab([x + back[0], y + back[1], seat_h + 0.25], [s, 0.04, 0.45], yaw, label, mat, tex))
    for sx in (-1, 1):
        for sy in (-1, 1):
            off = rot @ np.array([sx * (s / 2 - 0.03), sy * (s / 2 - 0.03), 0.0])
            prims.append(
                slab(
                    [x + off[0], y + off[1], (seat_h - 0.02) / 2],
                    [0.035, 0.035, seat_h - 0.02],
                    yaw,
                    label,
                    mat,
                    tex,
                )
            )
    return prims


def _cabinet(rng, x, y, yaw, size) -> list:
    w, d, h = size
    mat = pick_material(rng, 0.25, 0.2)
    tex = surface_texture(rng, mat, axis=2 if rng.random() < 0.5 else 0)
    prims = [slab([x, y, h / 2], [w, d, h], yaw, LABEL_IDS["cabinet"], mat, tex)]
    rot = yaw_matrix(yaw)
    front = rot @ np.array([0.0, d / 2 + 0.01, 0.0])
    # a handle strip: a small depth edge and a strong colour edge on the front
    prims.append(
        slab(
            [x + front[0], y + front[1], h * 0.75],
            [0.12, 0.02, 0.02],
            yaw,
            LABEL_IDS["cabinet"],
            METAL,
            surface_texture(rng, METAL),
        )
    )
    return prims


def _shelf(rng, x, y, yaw, size) -> list:
    w, d, h = size
    label = LABEL_IDS["shelf"]
    mat = DARK if rng.random() < 0.2 else MATTE
    tex = surface_texture(rng, mat)
    rot = yaw_matrix(yaw)
    prims = []
    for sx in (-1, 1):
        off = rot @ np.array([sx * (w / 2 - 0.01), 0.0, 0.0])
        prims.append(slab([x + off[0], y + off[1], h / 2], [0.02, d, h], yaw, label, mat, tex))
    back = rot @ np.array([0.0, -d / 2 + 0.005, 0.0])
    prims.append(slab([x + back[0], y + back[1], h / 2], [w, 0.01, h], yaw, label, mat, tex))
    n_boards = int(rng.integers(3, 6))
    for k in range(n_boards):
        z = 0.02 + k * (h - 0.04) / (n_boards - 1)
        prims.append(slab([x, y, z], [w - 0.04, d, 0.02], yaw, label, mat, tex))
        if k < n_boards - 1 and rng.random() < 0.8:
            book_h = min(rng.uniform(0.15, 0.3), (h - 0.04) / (n_boards - 1) - 0.03)
            book_w = (w - 0.04) * rng.uniform(0.4, 0.95)
            dx = rng.uniform(-1, 1) * (w - 0.04 - book_w) / 2
            off = rot @ np.array([dx, 0.0, 0.0])
            prims.append(
                slab(
                    [x + off[0], y + off[1], z + 0.01 + book_h / 2],
                    [book_w, d * 0.8, book_h],
                    yaw,
                    LABEL_IDS["object"],
                    MATTE,
                    Texture(
                        "books", scale=float(rng.uniform(0.02, 0.05)), axis=0, seed=int(rng.integers(1 << 30))
                    ),
                )
            )
    return prims


def _sofa(rng, x, y, yaw, size) -> list:
    w, d, _ = size
    mat = DARK if rng.random() < 0.35 else MATTE
    tex = fabric(rng, dark=mat == DARK)
    label = LABEL_IDS["sofa"]
    rot = yaw_matrix(yaw)
    prims = [slab([x, y, 0.22], [w, d, 0.44], yaw, label, mat, tex)]
    back = rot @ np.array([0.0, -d / 2 + 0.1, 0.0])
    prims.append(slab([x + back[0], y + back[1], 0.6], [w, 0.2, 0.35], yaw, label, mat, tex))
    for sx in (-1, 1):
        arm = rot @ np.array([sx * (w / 2 - 0.08), 0.0, 0.0])
        prims.append(slab([x + arm[0], y + arm[1], 0.3], [0.16, d, 0.6], yaw, label, mat, tex))
    return prims


def _lamp(rng, x, y) -> list:
    h = rng.uniform(1.3, 1.7)
    r = rng.uniform(0.12, 0.2)
    return [
        Cylinder(np.array([x, y, 0.0]), 0.015, h, LABEL_IDS["lamp"], METAL, surface_texture(rng, METAL)),
        Cylinder(
            np.array([x, y, 0.0]), 0.15, 0.02, LABEL_IDS["lamp"], DARK, Texture("solid", (0.05, 0.05, 0.05))
        ),
        Sphere(
            np.array([x, y, h + r * 0.8]), r, LABEL_IDS["lamp"], MATTE, Texture("solid", (0.95, 0.93, 0.85))
        ),
    ]


def _bin(rng, x, y) -> list:
    mat = pick_material(rng, 0.4, 0.4)
    return [
        Cylinder(
            np.array([x, y, 0.0]),
            rng.uniform(0.12, 0.2),
            rng.uniform(0.3, 0.5),
            LABEL_IDS["object"],
            mat,
            surface_texture(rng, mat),
        )
    ]


def _ball(rng, x, y) -> list:
    r = rng.uniform(0.12, 0.35)
    mat = pick_material(rng, 0.2, 0.2)
    return [Sphere(np.array([x, y, r]), r, LABEL_IDS["object"], mat, surface_texture(rng, mat))]


def _column(rng, x, y, ceiling) -> list:
    return [
        Cylinder(
            np.array([x, y, 0.0]), rng.uniform(0.15, 0.3), ceiling, LABEL_IDS["column"], MATTE, paint(rng)
        )
    ]


def _partition(rng, x, y, yaw) -> list:
    w, h = rng.uniform(0.8, 1.6), rng.uniform(1.6, 2.0)
    return [
        slab(
            [x, y, h / 2],
            [w, 0.012, h],
            yaw,
            LABEL_IDS["glass partition"],
            GLASS,
            surface_texture(rng, GLASS),
        )
    ]


#: Relative frequencies of the furniture kinds.
_KINDS = {
    "table": 3.0,
    "chair": 2.0,
    "cabinet": 2.5,
    "shelf": 1.5,
    "sofa": 1.0,
    "lamp": 0.7,
    "bin": 1.0,
    "ball": 1.0,
    "column": 0.4,
    "partition": 0.5,
}
_AGAINST_WALL = {"cabinet", "shelf", "sofa"}
_FOOTPRINT = {
    "table": 0.7,
    "chair": 0.3,
    "lamp": 0.2,
    "bin": 0.2,
    "ball": 0.3,
    "column": 0.3,
    "partition": 0.7,
}


def _wall_piece_size(kind: str, rng) -> tuple[float, float, float]:
    if kind == "cabinet":
        tall = rng.random() < 0.35
        return (
            rng.uniform(0.5, 1.3),
            rng.uniform(0.4, 0.6),
            rng.uniform(1.6, 2.1) if tall else rng.uniform(0.5, 1.1),
        )
    if kind == "shelf":
        return rng.uniform(0.6, 1.2), rng.uniform(0.28, 0.4), rng.uniform(1.0, 2.0)
    return rng.uniform(1.4, 2.2), rng.uniform(0.8, 0.95), 0.8


def furnish(rng, room, cam_xy, yaw, hfov) -> list:
    lx, ly, hz = room
    prims: list = []
    taken: list[tuple[float, float, float]] = []  # (x, y, radius) footprints
    n_objects = int(rng.integers(5, 16))
    kinds = list(_KINDS)
    weights = np.array([_KINDS[k] for k in kinds])
    # a kind that does not fit is replaced by another draw, so small rooms fill up with
    # smaller pieces instead of ending up nearly empty
    for _attempt in range(40 * n_objects):
        if len(taken) == n_objects:
            break
        kind = str(rng.choice(kinds, p=weights / weights.sum()))
        placed = _place(kind, rng, room, cam_xy, yaw, hfov, taken)
        if placed is not None:
            new_prims, footprint = placed
            prims.extend(new_prims)
            taken.append(footprint)
    prims.extend(_pictures(rng, room, cam_xy, yaw))
    return prims


def _place(kind, rng, room, cam_xy, yaw, hfov, taken):
    lx, ly, hz = room
    # a bearing inside the field of view, so objects overlap in the image
    bearing = yaw + rng.uniform(-0.45, 0.45) * hfov
    direction = np.array([math.sin(bearing), math.cos(bearing)])
    if kind in _AGAINST_WALL:
        w, d, h = _wall_piece_size(kind, rng)
        hit, normal = _wall_hit(cam_xy, direction, lx, ly)
        face_yaw = math.atan2(-normal[0], normal[1])  # local +y (front) along the wall's inward normal
        centre = hit + normal * (d / 2 + 0.01)
        tangent = np.array([normal[1], -normal[0]])
        centre = centre + tangent * rng.uniform(-0.3, 0.3)
        radius = 0.5 * math.hypot(w, d)
        if not _fits(centre, radius, lx, ly, taken, cam_xy, slack=d / 2 + 0.02):
            return None
        x, y = centre
        if kind == "cabinet":
            new = _cabinet(rng, x, y, face_yaw, (w, d, h))
        elif kind == "shelf":
            new = _shelf(rng, x, y, face_yaw, (w, d, h))
        else:
            new = _sofa(rng, x, y, face_yaw, (w, d, h))
        return new, (x, y, radius)
    reach = _wall_hit(cam_xy, direction, lx, ly)[0]
    max_dist = float(np.linalg.norm(reach - cam_xy)) - 0.3
    if max_dist < 1.0:
        return None
    dist = rng.uniform(0.9, max_dist)
    x, y = cam_xy + dist * direction
    radius = _FOOTPRINT[kind]
    if not _fits((x, y), radius, lx, ly, taken, cam_xy):
        return None
    obj_yaw = rng.uniform(-math.pi, math.pi)
    if kind == "table":
        new = _table(rng, x, y, obj_yaw)
    elif kind == "chair":
        new = _chair(rng, x, y, obj_yaw)
    elif kind == "lamp":
        new = _lamp(rng, x, y)
    elif kind == "bin":
        new = _bin(rng, x, y)
    elif kind == "ball":
        new = _ball(rng, x, y)
    elif kind == "column":
        new = _column(rng, x, y, hz)
    else:
        new = _partition(rng, x, y, obj_yaw)
    return new, (x, y, radius)


def _wall_hit(origin, direction, lx, ly):
    """Where a floor ray from inside the room meets a wall, and that wall's inward normal."""
    best = (math.inf, None)
    for axis, bound, normal in ((0, 0.0, (1, 0)), (0, lx, (-1, 0)), (1, 0.0, (0, 1)), (1, ly, (0, -1))):
        if abs(direction[axis]) < 1e-9:
            continue
        t = (bound - origin[axis]) / direction[axis]
        if 0 < t < best[0]:
            best = (t, np.array(normal, float))
    return origin + best[0] * direction, best[1]


def _fits(centre, radius, lx, ly, taken, cam_xy, slack: float = 0.0) -> bool:
    x, y = centre
    margin = radius - slack
    if x - margin < 0.02 or x + margin > lx - 0.02 or y - margin < 0.02 or y + margin > ly - 0.02:
        return False
    if math.hypot(x - cam_xy[0], y - cam_xy[1]) < radius + 0.6:
        return False
    return all(math.hypot(x - tx, y - ty) >= radius + tr for tx, ty, tr in taken)


def _pictures(rng, room, cam_xy, yaw) -> list:
    """1–3 thin framed pictures on the wall(s) the camera looks at: colour edges, tiny depth edges."""
    lx, ly, hz = room
    prims = []
    for _ in range(int(rng.integers(1, 4))):
        bearing = yaw + rng.uniform(-0.5, 0.5)
        hit, normal = _wall_hit(cam_xy, np.array([math.sin(bearing), math.cos(bearing)]), lx, ly)
        w, h = rng.uniform(0.3, 1.0), rng.uniform(0.3, 0.8)
        face_yaw = math.atan2(-normal[0], normal[1])
        centre = [*(hit + normal * 0.01), rng.uniform(1.2, min(2.0, hz - h / 2 - 0.1))]
        prims.append(
            slab(
                centre,
                [w, 0.02, h],
                face_yaw,
                LABEL_IDS["picture"],
                MATTE,
                Texture(
                    "noise",
                    tuple(rng.uniform(0.05, 0.95, 3)),
                    tuple(rng.uniform(0.05, 0.95, 3)),
                    float(rng.uniform(0.05, 0.2)),
                    seed=int(rng.integers(1 << 30)),
                ),
            )
        )
    return prims

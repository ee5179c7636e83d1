"""What a scene's surfaces are: material ids (what a depth sensor sees) and semantic class ids."""

from __future__ import annotations

__all__ = ["MATTE", "DARK", "METAL", "GLASS", "MATERIAL_NAMES", "LABEL_NAMES", "LABEL_IDS"]

#: Material ids of ``Scene.material``: what a depth sensor sees of the surface.
#: matte: diffuse, bright enough (walls, wood, fabric); dark: low IR albedo (black plastic,
#: screens, dark fabric); metal: glossy/specular; glass: transparent.
MATTE, DARK, METAL, GLASS = 0, 1, 2, 3
MATERIAL_NAMES: dict[int, str] = {MATTE: "matte", DARK: "dark", METAL: "metal", GLASS: "glass"}

#: Semantic class ids of ``Scene.labels`` (0 = unlabelled never occurs: every ray hits the room).
LABEL_NAMES: dict[int, str] = {
    0: "unlabelled",
    1: "wall",
    2: "floor",
    3: "ceiling",
    4: "table",
    5: "chair",
    6: "cabinet",
    7: "shelf",
    8: "sofa",
    9: "lamp",
    10: "picture",
    11: "monitor",
    12: "object",
    13: "column",
    14: "glass partition",
}
LABEL_IDS: dict[str, int] = {name: i for i, name in LABEL_NAMES.items()}

"""Procedural indoor RGB-D scenes with exact ground truth, and a depth sensor simulated on them.

:func:`generate_scene` builds a room (a box of random size, camera inside at a plausible
height and tilt) furnished with 5–15 furniture-like objects made of boxes, thin slabs,
vertical cylinders and spheres, and renders it by exact ray casting: true depth (camera z),
true normals, a material id and a semantic label per pixel, and an RGB image with procedural
textures and Lambertian shading from a point light (Blinn–Phong highlights on metal, glass
blended with what is behind it). Same seed, same scene.
:class:`~geosparse.scenes.sensor.StructuredLightSensor` turns a scene into the raw depth a
Kinect v1-like sensor would return.

Frames
------
World: x, y span the floor, z up, metres. Camera: x right, y down, z forward (the house
convention); ``Scene.camera_rotation`` maps camera to world directions and
``Scene.camera_position`` is the optical centre in world coordinates.

Rays are given as an origin in the camera frame and normalised image coordinates
``q = (x/z, y/z)``; the ray through q is ``origin + t·(qx, qy, 1)``, so the hit parameter
``t`` *is* the depth along the camera's z axis measured from the origin. A projector that
shares the camera's orientation (the structured-light sensor of :mod:`geosparse.scenes.sensor`)
casts rays the same way.

Modules, each importing only those above it
-------------------------------------------
``surfaces`` (material and class ids), ``textures``, ``transforms``, ``primitives``,
``raycast``, ``render`` (:class:`Scene`, :func:`render_scene`), ``appearance`` (random
materials and textures), ``furnishing``, ``room`` (:func:`generate_scene`), ``sensor``, and
``figures`` (the scene picture; matplotlib, so not imported here).
"""

from .primitives import Box, Cylinder, Plane, Sphere, slab
from .raycast import Hits, cast_rays
from .render import Scene, render_scene
from .room import generate_scene, room_planes
from .sensor import StructuredLightSensor
from .surfaces import DARK, GLASS, LABEL_IDS, LABEL_NAMES, MATERIAL_NAMES, MATTE, METAL
from .textures import Texture
from .transforms import camera_rotation

__all__ = [
    "Scene",
    "Hits",
    "Texture",
    "Plane",
    "Box",
    "Cylinder",
    "Sphere",
    "slab",
    "generate_scene",
    "render_scene",
    "cast_rays",
    "camera_rotation",
    "room_planes",
    "StructuredLightSensor",
    "MATTE",
    "DARK",
    "METAL",
    "GLASS",
    "MATERIAL_NAMES",
    "LABEL_NAMES",
    "LABEL_IDS",
]

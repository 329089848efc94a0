"""What a camera at a given pose sees of a PV plant: `render_view`.

The caller gives the 3×3 homography from ground ENU metres (east, north, 1) to pixels
(u, v, 1), with (0, 0) at the top-left corner of the image and a pixel's centre at +0.5:
the convention of `survey.projection.ground_to_image(camera, pose)`, which is how the
simulation gets it. Tables are polygons in the same ENU metres (the plant's tables near
the frame; the rest are skipped cheaply). Nothing here knows about cameras or poses: a
homography in, pixels out, deterministic for the same arguments.

Drawing order: ground (texture as a function of world position, `quality.synth.ground`),
the tables' cast shadows, the tables (module grid, cells, frames, inter-module gaps:
`quality.synth.tables`), then the same capture pipeline as every synthetic frame
(`quality.synth.render`: glare, optics, motion and defocus, exposure, noise, encoding),
so the scorers see the same defects as on any other generated frame.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np
from numpy.typing import NDArray

from quality.synth import ground, tables
from quality.synth.looks import GROUNDS, ViewScene, rgb_table, thermal_table
from quality.synth.render import Defects, Kind, expose_rgb, expose_thermal, lens_cap_kelvin

FloatArray = NDArray[np.float32]
Matrix = NDArray[np.float64]

MAX_SIDE_PX = 10_000
PLANT_CACHE = 16  # fitted plants kept (a mission has one)
MIN_SIDE_PX = 16
SHADOW_SUBPIXEL_BITS = 4
__all__ = ["ViewScene", "render_view"]

@dataclass(frozen=True)
class _Geometry:
    """A validated homography in OpenCV pixel centres, the ground the frame sees and its
    finest ground sampling."""

    image_from_world: Matrix
    footprint: Matrix   # 4×2 ENU: the image's corners on the ground
    gsd_min_m: float


def _geometry(homography: NDArray[np.floating], width: int, height: int) -> _Geometry:
    h = np.asarray(homography, np.float64)
    if h.shape != (3, 3) or not np.all(np.isfinite(h)):
        raise ValueError(f"homography must be a finite 3×3 matrix, got shape {h.shape}")
    scale = float(np.abs(h).max())
    if scale == 0.0 or abs(float(np.linalg.det(h))) <= 1e-12 * scale**3:
        raise ValueError("homography is singular: it does not map the ground to the image")
    world_from_corner = np.asarray(np.linalg.inv(h), np.float64)
    corners = np.array([[0.0, 0.0, 1.0], [width, 0.0, 1.0], [width, height, 1.0],
                        [0.0, height, 1.0], [width / 2, height / 2, 1.0]])
    rays = corners @ world_from_corner.T
    # a ground point is in front of the camera when its projective weight keeps one sign
    # over the frame; corners on the other side of the horizon flip it
    weight = rays[:, 2] * np.sign(rays[4, 2])
    if np.any(weight <= 1e-12 * np.abs(rays[:, 2]).max()):
        raise ValueError("the frame sees the horizon: a corner of the image does not "
                         "look at the ground")
    ground_pts = rays[:, :2] / rays[:, 2:3]
    depth = float(np.append(ground_pts[4], 1.0) @ h[2])  # z of the centre's ground point
    if depth <= 0:
        raise ValueError("the homography puts the ground behind the camera")
    # metres per pixel at each corner, in the finest direction: the smaller singular value
    # of the local Jacobian
    gsd = []
    for x, y in corners[:, :2]:
        jac = _jacobian(world_from_corner, x, y)
        gsd.append(float(np.linalg.svd(jac, compute_uv=False).min()))
    shift = np.array([[1.0, 0.0, -0.5], [0.0, 1.0, -0.5], [0.0, 0.0, 1.0]])
    return _Geometry(image_from_world=shift @ h, footprint=ground_pts[:4],
                     gsd_min_m=min(gsd))


def _jacobian(world_from_image: Matrix, x: float, y: float) -> Matrix:
    """d(east, north)/d(u, v) of a homography at pixel (x, y)."""
    p = world_from_image @ np.array([x, y, 1.0])
    w = p[2]
    rows = world_from_image[:2, :2] / w - np.outer(p[:2], world_from_image[2, :2]) / w**2
    return np.asarray(rows, np.float64)


def _clip_to_footprint(points: Matrix, footprint: Matrix) -> Matrix | None:
    """The convex polygon `points` (ENU) cut to the frame's footprint, or None."""
    centre = footprint.mean(axis=0)
    area, inside = cv2.intersectConvexConvex((points - centre).astype(np.float32),
                                             (footprint - centre).astype(np.float32))
    if area <= 0.0 or inside is None:
        return None
    return np.asarray(inside.reshape(-1, 2) + centre, np.float64)


def _project(image_from_world: Matrix, points: Matrix) -> Matrix:
    mapped = np.column_stack([points, np.ones(len(points))]) @ image_from_world.T
    return np.asarray(mapped[:, :2] / mapped[:, 2:3], np.float64)


def _light_mask(geo: _Geometry, plant: Sequence[tables.Table], scene: ViewScene,
                width: int, height: int) -> NDArray[np.uint8] | None:
    """Direct sunlight reaching the ground, 255 = all of it, lower in the tables' cast
    shadows (anti-aliased edges); None when no shadow falls in the frame."""
    length = scene.table_height_m / math.tan(math.radians(scene.sun_elevation_deg))
    if length <= 1e-3 or scene.shadow_depth <= 0.0:
        return None
    away = math.radians(scene.sun_azimuth_deg + 180.0)
    offset = np.array([math.sin(away), math.cos(away)]) * length
    shade = round(255.0 * (1.0 - scene.shadow_depth))
    mask: NDArray[np.uint8] | None = None
    scale = 1 << SHADOW_SUBPIXEL_BITS
    for t in plant:
        rect = np.array([[0.0, 0.0], [t.length_m, 0.0], [t.length_m, t.depth_m],
                         [0.0, t.depth_m]])
        world = np.column_stack([rect, np.ones(4)]) @ t.world_from_table.T
        clipped = _clip_to_footprint(world[:, :2] + offset, geo.footprint)
        if clipped is None:
            continue
        if mask is None:
            mask = np.full((height, width), 255, np.uint8)
        pixels = _project(geo.image_from_world, clipped)
        cv2.fillPoly(mask, [np.rint(pixels * scale).astype(np.int32)], shade,
                     lineType=cv2.LINE_AA, shift=SHADOW_SUBPIXEL_BITS)
    return mask


def _texel_m(geo: _Geometry, table: tables.Table,
             window: tuple[float, float, float, float]) -> float:
    """Texture sampling for a table window: its finest ground sampling in the frame
    (never finer than needed to keep the texture within `MAX_TEXTURE_PX`)."""
    u0, v0, u1, v1 = window
    image_from_table = geo.image_from_world @ table.world_from_table
    table_from_image = np.asarray(np.linalg.inv(image_from_table), np.float64)
    finest = math.inf
    for u, v in ((u0, v0), (u1, v0), (u1, v1), (u0, v1)):
        p = image_from_table @ np.array([u, v, 1.0])
        jac = _jacobian(table_from_image, p[0] / p[2], p[1] / p[2])
        finest = min(finest, float(np.linalg.svd(jac, compute_uv=False).min()))
    area = (u1 - u0) * (v1 - v0)
    return max(finest, math.sqrt(area / tables.MAX_TEXTURE_PX), 1e-4)


def _image_from_texel(geo: _Geometry, table: tables.Table, tx: tables.TableTexels,
                      ) -> Matrix:
    (u0, v0), texel_m = tx.origin, tx.texel_m
    table_from_texel = np.array([[texel_m, 0.0, u0 + 0.5 * texel_m],
                                 [0.0, texel_m, v0 + 0.5 * texel_m], [0.0, 0.0, 1.0]])
    return np.asarray(geo.image_from_world @ table.world_from_table @ table_from_texel)


@lru_cache(maxsize=PLANT_CACHE)
def _plant(raw: bytes, rows: tuple[int, ...], spec: tables.ModuleSpec,
           ) -> tuple[tuple[tables.Table, ...], NDArray[np.float64]]:
    """The fitted tables of a plant (given as its polygons' bytes and vertex counts) and
    their bounding boxes (N×4: east and north minimum, maximum)."""
    points = np.frombuffer(raw, np.float64).reshape(-1, 2)
    fitted = []
    start = 0
    for index, count in enumerate(rows):
        try:
            fitted.append(tables.table_from_polygon(points[start:start + count], spec))
        except ValueError as exc:
            raise ValueError(f"table {index}: {exc}") from None
        start += count
    bounds = np.array([t.bounds for t in fitted], np.float64).reshape(-1, 4)
    return tuple(fitted), bounds


def _tables_near(tables_enu: Sequence[NDArray[np.floating]], spec: tables.ModuleSpec,
                 footprint: Matrix) -> list[tables.Table]:
    """The tables whose bounding box meets the footprint's. A plant's fitted tables are
    cached by its polygons, so a mission's frames fit each table once; ValueError names
    the index of a bad polygon."""
    polygons = []
    for index, polygon in enumerate(tables_enu):
        try:
            points = np.ascontiguousarray(polygon, np.float64)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"table {index}: {exc}") from None
        if points.ndim != 2 or points.shape[1] != 2 or points.shape[0] < 3:
            raise ValueError(f"table {index}: a table polygon must be N×2 ENU metres with "
                             f"N >= 3, got shape {points.shape}")
        polygons.append(points)
    if not polygons:
        return []
    fitted, bounds = _plant(b"".join(p.tobytes() for p in polygons),
                            tuple(len(p) for p in polygons), spec)
    lo, hi = footprint.min(axis=0), footprint.max(axis=0)
    near = ((bounds[:, 2] >= lo[0]) & (bounds[:, 0] <= hi[0])
            & (bounds[:, 3] >= lo[1]) & (bounds[:, 1] <= hi[1]))
    return [fitted[i] for i in np.flatnonzero(near)]


def _validate(size: tuple[int, int], kind: str) -> tuple[int, int]:
    if kind not in ("rgb", "thermal"):
        raise ValueError(f"kind must be 'rgb' or 'thermal', got {kind!r}")
    if (len(size) != 2 or any(isinstance(v, bool) or not isinstance(v, int | np.integer)
                              for v in size)):
        raise ValueError(f"size must be (width, height) in whole pixels, got {size!r}")
    width, height = int(size[0]), int(size[1])
    if not (MIN_SIDE_PX <= width <= MAX_SIDE_PX and MIN_SIDE_PX <= height <= MAX_SIDE_PX):
        raise ValueError(f"frame size {width}x{height} out of range "
                         f"{MIN_SIDE_PX}..{MAX_SIDE_PX}")
    return width, height


def render_view(homography: NDArray[np.floating], size: tuple[int, int],
                tables_enu: Sequence[NDArray[np.floating]], kind: Kind,
                defects: Defects | None = None, *, seed: int = 0,
                scene: ViewScene | None = None, bits: int = 16,
                ) -> NDArray[np.uint8 | np.uint16]:
    """The frame a camera sees of a plant: RGB H×W×3 uint8, or thermal H×W uint16 raw
    counts (`bits=8`: an 8-bit auto-gain preview).

    `homography`: ground ENU (east, north, 1) → pixels, corner-origin pixel coordinates
    (`survey.projection.ground_to_image`). `size`: (width, height). `tables_enu`: table
    polygons, each N×2 ENU metres. `defects`: capture defects (default none). `seed`: the
    frame's own randomness (sensor noise, auto-exposure); the plant's look is `scene`'s.
    ValueError for a bad homography (singular, or the frame sees the horizon), size,
    kind, polygon, defects or scene.
    """
    width, height = _validate(size, kind)
    defects = defects or Defects()
    defects.check(kind)
    scene = scene or ViewScene()
    scene.check()
    geo = _geometry(homography, width, height)
    plant = _tables_near(tables_enu, scene.module, geo.footprint)
    rng = np.random.default_rng(seed)
    if kind == "thermal":
        sigma = 0.9 if scene.optics_sigma is None else scene.optics_sigma
        if defects.lens_cap:
            kelvin = lens_cap_kelvin(height, width, scene.ground_temp_c)
        else:
            kelvin = _thermal_canvas(geo, plant, scene, width, height)
        return expose_thermal(kelvin, sigma, defects, rng, counts_per_k=scene.counts_per_k,
                              offset_counts=scene.offset_counts, bits=bits)
    sigma = 0.7 if scene.optics_sigma is None else scene.optics_sigma
    return expose_rgb(_rgb_canvas(geo, plant, scene, width, height), sigma, defects, rng)


def _visible(geo: _Geometry, plant: Sequence[tables.Table], spec: tables.ModuleSpec,
             ) -> list[tuple[tables.Table, tables.TableTexels, Matrix]]:
    """Each table the frame sees, with its window's texels and texel→pixel map."""
    seen = []
    for t in plant:
        window = tables.window_in_table(t, geo.footprint)
        if window is None:
            continue
        tx = tables.texels(t, spec, window, _texel_m(geo, t, window))
        seen.append((t, tx, _image_from_texel(geo, t, tx)))
    return seen


def _rgb_canvas(geo: _Geometry, plant: Sequence[tables.Table], scene: ViewScene,
                width: int, height: int) -> list[FloatArray]:
    """Linear RGB radiance of the view before the optics, as three planes (worked in place:
    every fresh full-size array costs its page faults)."""
    look = GROUNDS[scene.ground]
    g = ground.sample_ground(geo.image_from_world, width, height, geo.gsd_min_m,
                             world_seed=scene.world_seed, fine_weight=look.fine,
                             coarse_weight=look.coarse)
    lit = g.texture
    lit += np.float32(1.0)
    light = _light_mask(geo, plant, scene, width, height)
    if light is not None:
        cv2.multiply(lit, light, dst=lit, scale=1.0 / 255.0, dtype=cv2.CV_32F)
    second = g.mix  # becomes the lit share of the second material
    np.subtract(np.float32(1.0), second, out=second)
    cv2.multiply(second, lit, dst=second)
    first_colour, second_colour = look.first, look.second
    planes = [np.empty((height, width), np.float32) for _ in range(2)] + [lit]
    for c in range(3):  # lit last: it is overwritten by the last plane
        cv2.addWeighted(lit, first_colour[c], second, second_colour[c] - first_colour[c], 0.0,
                        dst=planes[c])
    for t, tx, image_from_texel in _visible(geo, plant, scene.module):
        layers, colours = rgb_table(t, tx, scene)
        tables.paste(planes, layers, colours, tx.separable(whole=1.0), image_from_texel)
    return planes


def _thermal_canvas(geo: _Geometry, plant: Sequence[tables.Table], scene: ViewScene,
                    width: int, height: int) -> FloatArray:
    """Apparent temperature (°C) of the view, before the optics: ground a few kelvin
    around `ground_temp_c` (dry soil warmer than grass), cooler in the tables' shadows."""
    look = GROUNDS[scene.ground]
    g = ground.sample_ground(geo.image_from_world, width, height, geo.gsd_min_m,
                             world_seed=scene.world_seed, fine_weight=look.thermal_k,
                             coarse_weight=look.thermal_k)
    kelvin = g.texture
    kelvin += np.float32(scene.ground_temp_c + 2.0)
    cv2.scaleAdd(g.mix, -4.0, kelvin, dst=kelvin)  # dry soil (mix 0) 4 K warmer than grass
    light = _light_mask(geo, plant, scene, width, height)
    if light is not None:
        # 255 − light is 255·shadow_depth in full shade: 6·shadow_depth K cooler there
        shaded = np.subtract(np.float32(255.0), light, dtype=np.float32)
        cv2.scaleAdd(shaded, -6.0 / 255.0, kelvin, dst=kelvin)
    for t, tx, image_from_texel in _visible(geo, plant, scene.module):
        tables.paste([kelvin], [thermal_table(t, tx, scene)], [[1.0]],
                     tx.separable(whole=1.0), image_from_texel)
    return kelvin

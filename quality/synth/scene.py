"""A PV plant seen from above: a randomised scene description and its radiance maps.

`random_scene` draws a plausible nadir view (module size, row pitch, orientation, ground,
shadows, ground-control targets, white structures, hot cells and bypass diodes) from a
seed; `rgb_radiance` and `thermal_kelvin` turn it into a linear colour image or a
temperature map (°C) in the plant's own axis-aligned frame, rotated into the camera frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from quality.synth.layout import (
    AxisLayout,
    AxisProfile,
    axis_profile,
    index_grid,
    outer,
    shifted,
    soft_band,
)

FloatArray = NDArray[np.float32]
IntArray = NDArray[np.int64]


@dataclass(frozen=True)
class Target:
    """A ground object seen from above: a black/white checker (GCP) or a white roof."""

    x: float      # top-left corner, fraction of frame width
    y: float      # top-left corner, fraction of frame height
    size: float   # edge (checker) or width (roof), fraction of the frame's long side
    checker: bool = True


@dataclass(frozen=True)
class Scene:
    """Everything that makes one plant view; sizes are in output pixels."""

    along: AxisLayout          # along the rows
    across: AxisLayout         # across the rows
    angle_deg: float           # direction of the rows in the image (0 = horizontal)
    path_y: float              # gravel path centre, fraction of height (<0: none)
    path_width: float          # fraction of height
    shadow_dx: float           # table shadow offset, pixels
    shadow_dy: float
    shadow_depth: float        # 0 = no shadow, 1 = black
    targets: tuple[Target, ...] = ()
    hot_cells: int = 0
    diodes: int = 0
    optics_sigma: float = 0.7  # the camera's own point spread (Gaussian sigma, pixels)
    texture_seed: int = 0
    ground_temp_c: float = 25.0
    panel_delta_k: float = 12.0


def random_scene(width: int, height: int, rng: np.random.Generator,
                 thermal: bool = False) -> Scene:
    """A plausible nadir view of a ground-mounted plant filling a width×height frame."""
    long_side = max(width, height)
    cell_px = float(rng.uniform(0.006, 0.022) * long_side)
    portrait = bool(rng.random() < 0.6)
    cells_along, cells_across = (6, 10) if portrait else (10, 6)
    modules_across = int(rng.integers(1, 3)) if portrait else int(rng.integers(2, 5))
    frame_px = cell_px * float(rng.uniform(0.12, 0.3))
    module_gap = cell_px * float(rng.uniform(0.05, 0.3))
    across_mod = cells_across * cell_px + 2 * frame_px
    table_across = modules_across * across_mod + (modules_across - 1) * module_gap
    along = AxisLayout(
        cells=cells_along, cell_px=cell_px, modules=int(rng.integers(6, 20)),
        frame_px=frame_px, module_gap_px=module_gap,
        cell_gap_px=cell_px * float(rng.uniform(0.03, 0.1)),
        table_gap_px=cell_px * float(rng.uniform(2.0, 12.0)),
        offset_px=float(rng.uniform(-0.5, 0.0) * long_side),
    )
    across = AxisLayout(
        cells=cells_across, cell_px=cell_px, modules=modules_across,
        frame_px=frame_px, module_gap_px=module_gap,
        cell_gap_px=along.cell_gap_px,
        table_gap_px=table_across * float(rng.uniform(0.5, 2.0)),
        offset_px=float(rng.uniform(-1.0, 0.0) * table_across),
    )
    angle = float(rng.uniform(-12.0, 12.0)) if rng.random() < 0.6 else 0.0
    if rng.random() < 0.35:
        angle += 90.0
    shadow_len = table_across * float(rng.uniform(0.1, 0.6))
    shadow_dir = float(rng.uniform(0.0, 2.0 * math.pi))
    targets: list[Target] = []
    for _ in range(int(rng.integers(0, 3))):
        targets.append(Target(float(rng.uniform(0.05, 0.85)), float(rng.uniform(0.05, 0.85)),
                              float(rng.uniform(0.015, 0.03))))
    if rng.random() < 0.3:
        targets.append(Target(float(rng.uniform(0.0, 0.8)), float(rng.uniform(0.0, 0.8)),
                              float(rng.uniform(0.04, 0.1)), checker=False))
    return Scene(
        along=along, across=across, angle_deg=angle,
        path_y=float(rng.uniform(0.1, 0.9)) if rng.random() < 0.5 else -1.0,
        path_width=float(rng.uniform(0.03, 0.1)),
        shadow_dx=shadow_len * math.cos(shadow_dir), shadow_dy=shadow_len * math.sin(shadow_dir),
        shadow_depth=float(rng.uniform(0.3, 0.7)),
        targets=tuple(targets),
        hot_cells=int(rng.integers(0, 6)) if thermal else 0,
        diodes=int(rng.integers(0, 3)) if thermal else 0,
        optics_sigma=float(rng.uniform(0.7, 1.1) if thermal else rng.uniform(0.5, 0.9)),
        texture_seed=int(rng.integers(0, 2**31)),
        ground_temp_c=float(rng.uniform(10.0, 40.0)),
        panel_delta_k=float(rng.uniform(5.0, 25.0)),
    )


@dataclass(frozen=True)
class _Maps:
    """Per-pixel coverage of each material in the plant frame (canvas size)."""

    ground: FloatArray
    frame: FloatArray
    backsheet: FloatArray
    cell: FloatArray
    shadow: FloatArray
    path: FloatArray
    x: AxisProfile
    y: AxisProfile


def _canvas_size(width: int, height: int, angle_deg: float) -> tuple[int, int]:
    c, s = abs(math.cos(math.radians(angle_deg))), abs(math.sin(math.radians(angle_deg)))
    return math.ceil(width * c + height * s) + 2, math.ceil(width * s + height * c) + 2


def _blur_1d(profile: FloatArray, sigma: float) -> FloatArray:
    out = cv2.GaussianBlur(profile[None, :], (0, 0), sigma, borderType=cv2.BORDER_REPLICATE)
    return np.asarray(out, np.float32).ravel()


def _maps(scene: Scene, cw: int, ch: int) -> _Maps:
    px, py = axis_profile(cw, scene.along), axis_profile(ch, scene.across)
    module = outer(py.module, px.module)
    inner = outer(py.inner, px.inner)
    cell = outer(py.cell, px.cell)
    soft = max(scene.along.cell_px * 0.5, 1.0)
    shadow = outer(_blur_1d(shifted(py.table, scene.shadow_dy), soft),
                   _blur_1d(shifted(px.table, scene.shadow_dx), soft))
    path = np.zeros((ch, 1), np.float32)
    if scene.path_y >= 0.0:
        band = soft_band(ch, scene.path_y * ch, scene.path_width * ch, soft * 2)
        path = band[:, None]
    return _Maps(ground=1.0 - module, frame=module - inner, backsheet=inner - cell, cell=cell,
                 shadow=shadow, path=path, x=px, y=py)


def _noise_field(rng: np.random.Generator, cw: int, ch: int, scale_px: float) -> FloatArray:
    """Smooth zero-mean noise with features about `scale_px` across, unit-ish amplitude."""
    gw, gh = max(2, int(cw / max(scale_px, 1.0)) + 2), max(2, int(ch / max(scale_px, 1.0)) + 2)
    small = rng.random((gh, gw), dtype=np.float32) - np.float32(0.5)
    # Cubic up to an eighth of the size, then linear: as smooth, and far cheaper than cubic
    # all the way from a tiny grid.
    mid = (max(cw // 8, gw), max(ch // 8, gh))
    smooth = cv2.resize(small, mid, interpolation=cv2.INTER_CUBIC)
    return np.asarray(cv2.resize(smooth, (cw, ch), interpolation=cv2.INTER_LINEAR), np.float32)


def _fine_texture(rng: np.random.Generator, cw: int, ch: int, cell_px: float) -> FloatArray:
    """Grass/gravel-like texture: patches with crisp borders at every scale from single
    pixels up to a few cells (soft-thresholded noise), about equal contrast per octave.

    Natural ground is made of objects (blades, stones, clumps) with edges, not of
    band-limited noise; crisp patch borders give real captures their fine detail.
    """
    pixel = rng.random((ch, cw), dtype=np.float32) - np.float32(0.5)
    tex = 0.4 * pixel
    scale = 2.0
    while scale <= cell_px * 4.0:
        patches = np.tanh(12.0 * _noise_field(rng, cw, ch, scale))
        tex += 0.25 * patches
        scale *= 2.0
    return tex


def _cell_table(py: AxisProfile, px: AxisProfile) -> tuple[IntArray, IntArray]:
    """Cell indices along y and x, shifted to start at 0 (rows/columns of a lookup table)."""
    return py.cell_index - py.cell_index.min(), px.cell_index - px.cell_index.min()


def _to_camera(canvas: FloatArray, scene: Scene, width: int, height: int) -> FloatArray:
    """Rotate the plant-frame canvas so rows run at `scene.angle_deg`, cropped to the frame."""
    ch, cw = canvas.shape[:2]
    if scene.angle_deg == 0.0 and (cw, ch) == (width + 2, height + 2):
        return np.ascontiguousarray(canvas[1:-1, 1:-1])
    a = math.radians(scene.angle_deg)
    c, s = math.cos(a), math.sin(a)
    ox, oy = (width - 1) / 2.0, (height - 1) / 2.0
    qx, qy = (cw - 1) / 2.0, (ch - 1) / 2.0
    matrix = np.array([[c, s, qx - c * ox - s * oy], [-s, c, qy + s * ox - c * oy]])
    out = cv2.warpAffine(canvas, matrix, (width, height),
                         flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                         borderMode=cv2.BORDER_REFLECT)
    return np.asarray(out, np.float32)


def _paint_targets(canvas: FloatArray, scene: Scene, maps: _Maps,
                   white: float, black: float) -> None:
    """Draw ground targets in the plant frame; one that would overlap a module is left out."""
    ch, cw = canvas.shape[:2]
    long_side = max(cw, ch)
    for t in scene.targets:
        x0, y0 = int(t.x * cw), int(t.y * ch)
        size = max(4, int(t.size * long_side))
        tall = size if t.checker else int(size * 0.6)
        if maps.ground[y0:y0 + tall, x0:x0 + size].min(initial=0.0) < 0.99:
            continue
        if t.checker:
            half = size // 2
            canvas[y0:y0 + half, x0:x0 + half] = black
            canvas[y0 + half:y0 + 2 * half, x0 + half:x0 + 2 * half] = black
            canvas[y0:y0 + half, x0 + half:x0 + 2 * half] = white
            canvas[y0 + half:y0 + 2 * half, x0:x0 + half] = white
        else:
            canvas[y0:y0 + tall, x0:x0 + size] = white


def rgb_radiance(scene: Scene, width: int, height: int) -> FloatArray:
    """Linear RGB radiance (white paint ≈ 0.9) of the scene, H×W×3 float32, before optics."""
    cw, ch = _canvas_size(width, height, scene.angle_deg)
    maps = _maps(scene, cw, ch)
    rng = np.random.default_rng(scene.texture_seed)
    tex = _fine_texture(rng, cw, ch, scene.along.cell_px)
    mix = np.clip(_noise_field(rng, cw, ch, max(cw, ch) / 4.0) * 2.0 + 0.5, 0.0, 1.0)
    lit = (1.0 + 0.35 * tex) * (1.0 - scene.shadow_depth * maps.shadow) * maps.ground
    on_path = lit * maps.path
    off_path = lit - on_path
    cy, cx = _cell_table(maps.y, maps.x)
    variation = rng.normal(1.0, 0.06, (int(cy.max()) + 1, int(cx.max()) + 1)).astype(np.float32)
    sky = 1.0 + 0.25 * _noise_field(rng, cw, ch, max(cw, ch) / 2.0)
    cells = index_grid(cy, cx, variation) * sky * maps.cell
    grey = 0.85 * maps.backsheet + 0.75 * maps.frame + 0.3 * on_path
    planes = cv2.merge([off_path * (1.0 - mix), off_path * mix, cells, grey])
    #                   grass   soil   cell   grey  (one row per output channel)
    colours = np.array([[0.10, 0.22, 0.035, 1.0],
                        [0.14, 0.18, 0.050, 1.0],
                        [0.05, 0.12, 0.130, 1.0]], np.float32)
    image = np.asarray(cv2.transform(planes, colours), np.float32)
    _paint_targets(image, scene, maps, 0.9, 0.03)
    return _to_camera(image, scene, width, height)


def thermal_kelvin(scene: Scene, width: int, height: int, rng: np.random.Generator) -> FloatArray:
    """Apparent temperature (°C) of the scene, H×W float32, before optics.

    Modules run `panel_delta_k` above the ground with per-module and per-cell spread;
    frames look cold (aluminium reflects the sky); hot cells run 4–25 K hotter and an
    active bypass diode heats a third of its module by 2–6 K.
    """
    cw, ch = _canvas_size(width, height, scene.angle_deg)
    maps = _maps(scene, cw, ch)
    tex_rng = np.random.default_rng(scene.texture_seed)
    tex = _fine_texture(tex_rng, cw, ch, scene.along.cell_px)
    ground = scene.ground_temp_c + 6.0 * tex - 6.0 * maps.shadow
    cy, cx = _cell_table(maps.y, maps.x)
    ny, nx = int(cy.max()) + 1, int(cx.max()) + 1
    cells = tex_rng.normal(0.0, 0.25, (ny, nx)).astype(np.float32)
    my, mx = ny // scene.across.cells + 1, nx // scene.along.cells + 1
    per_module = tex_rng.normal(0.0, 0.8, (my, mx)).astype(np.float32)
    cells += np.kron(per_module, np.ones((scene.across.cells, scene.along.cells)))[:ny, :nx]
    for _ in range(scene.hot_cells):
        cells[int(rng.integers(0, ny)), int(rng.integers(0, nx))] += float(rng.uniform(4, 25))
    for _ in range(scene.diodes):
        y0 = int(rng.integers(0, my)) * scene.across.cells
        third = max(1, scene.along.cells // 3)
        x0 = int(rng.integers(0, mx)) * scene.along.cells + int(rng.integers(0, 3)) * third
        cells[y0:y0 + scene.across.cells, x0:x0 + third] += float(rng.uniform(2, 6))
    cell_t = scene.ground_temp_c + scene.panel_delta_k + index_grid(cy, cx, cells)
    kelvin = ground * maps.ground + cell_t * (maps.cell + maps.backsheet)
    kelvin += (cell_t - 0.4 * scene.panel_delta_k) * maps.frame
    kelvin = np.ascontiguousarray(kelvin, np.float32)
    _paint_targets(kelvin, scene, maps, scene.ground_temp_c - 8.0, scene.ground_temp_c + 6.0)
    return _to_camera(kelvin, scene, width, height)

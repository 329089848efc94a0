"""How a plant looks, the same in every frame of a mission: `ViewScene` (ground, sun,
temperatures, the radiometric core, anomalies) and the textures of its ground materials
and tables, in linear RGB radiance and in apparent temperature (°C)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from quality.synth import tables

FloatArray = NDArray[np.float32]
Ground = Literal["grass", "gravel", "soil"]

# purposes of the per-table random draws (each its own stream)
_TINT, _MODULE_TEMP, _CELL_TEMP, _HOT, _DIODE = range(5)


@dataclass(frozen=True)
class GroundLook:
    """Linear RGB colours of the ground's two materials (mix 1 and 0), the brightness
    contrast of the fine (clumps, stones) and coarse (patches) texture bands, and the
    thermal contrast of the texture in kelvin."""

    first: tuple[float, float, float]
    second: tuple[float, float, float]
    fine: float
    coarse: float
    thermal_k: float


GROUNDS: dict[str, GroundLook] = {
    # green grass and dry patches: crisp clumps at every scale
    "grass": GroundLook((0.10, 0.14, 0.05), (0.22, 0.18, 0.12), 0.35, 0.35, 1.5),
    # dark and light gravel: crisp stones, little large-scale variation
    "gravel": GroundLook((0.17, 0.165, 0.155), (0.26, 0.25, 0.235), 0.5, 0.2, 1.2),
    # bare soil or sand (arid sites): pebbles and grain, soft moisture and colour variation
    "soil": GroundLook((0.20, 0.16, 0.11), (0.28, 0.23, 0.16), 0.15, 0.25, 0.8),
}
_CELL = np.array([0.035, 0.05, 0.13], np.float32)
_BACKSHEET, _FRAME, _UNDER_TABLE = 0.85, 0.75, 0.03


@dataclass(frozen=True)
class ViewScene:
    """The plant's look, the same for every frame of a mission (the world).

    `world_seed` fixes the ground texture and every table's random properties (cell tint,
    module temperatures, which cells are hot). Sun: azimuth clockwise from north and
    elevation, degrees; shadows fall away from it from `table_height_m`. Thermal: ground
    and module temperatures (°C; modules run `module_delta_k` warmer, their frames
    `frame_cooling_k` cooler than the cells: aluminium reflects the cold sky), the
    radiometric core's linear response (raw counts = `offset_counts` + `counts_per_k`
    per °C, as a 14-bit 640×512 core gives), and real anomalies: the fraction of cells
    that are hot spots (4–25 K) and of modules with an active bypass diode (a third of
    the module 2–6 K warmer). `optics_sigma` is the lens and sensor point spread in
    pixels (None: 0.7 for RGB, 0.9 for thermal).
    """

    world_seed: int = 0
    ground: Ground = "grass"
    module: tables.ModuleSpec = field(default_factory=tables.ModuleSpec)
    sun_azimuth_deg: float = 160.0
    sun_elevation_deg: float = 55.0
    table_height_m: float = 1.2
    shadow_depth: float = 0.55
    ground_temp_c: float = 28.0
    module_delta_k: float = 12.0
    frame_cooling_k: float = 4.0
    counts_per_k: float = 40.0
    offset_counts: float = 5800.0
    hot_cell_fraction: float = 0.0
    diode_fraction: float = 0.0
    optics_sigma: float | None = None

    def check(self) -> None:
        if self.ground not in GROUNDS:
            raise ValueError(f"ground must be one of {', '.join(GROUNDS)}, "
                             f"got {self.ground!r}")
        if not 0.0 < self.sun_elevation_deg <= 90.0:
            raise ValueError(f"sun_elevation_deg must be in (0, 90], got "
                             f"{self.sun_elevation_deg}")
        for name in ("hot_cell_fraction", "diode_fraction", "shadow_depth"):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise ValueError(f"{name} must be in [0, 1], got {value}")
        if self.counts_per_k <= 0:
            raise ValueError(f"counts_per_k must be > 0, got {self.counts_per_k}")


def rgb_table(table: tables.Table, tx: tables.TableTexels, scene: ViewScene,
               ) -> tuple[list[FloatArray], list[list[float]]]:
    """Layers (cells, grey) premultiplied by coverage, and their weight in each of R, G, B:
    dark blue cells with a per-cell tint and the sky's reflection (a gentle gradient over
    the table), white backsheet between cells, aluminium frames, shaded ground in the gaps."""
    tint = tables.cell_values(table, scene.world_seed, _TINT, 1.0, 0.06)
    rng = np.random.default_rng([scene.world_seed, table.ident, _TINT])
    slope_u, slope_v = (float(v) for v in rng.uniform(-0.2, 0.2, 2))
    sky_u = 1.0 + slope_u * (tx.u / np.float32(table.length_m) - np.float32(0.5))
    sky_v = 1.0 + slope_v * (tx.v / np.float32(table.depth_m) - np.float32(0.5))
    cells = tx.per_cell(tint, tx.across.cell * sky_v, tx.along.cell * sky_u)
    grey = tx.separable(whole=_UNDER_TABLE, module=_FRAME - _UNDER_TABLE,
                        inner=_BACKSHEET - _FRAME, cell=-_BACKSHEET)
    return [cells, grey], [[float(c), 1.0] for c in _CELL]


def cell_temperatures(table: tables.Table, scene: ViewScene) -> FloatArray:
    """°C of every cell: module and cell spread, hot spots and active bypass diodes."""
    cells = tables.cell_values(table, scene.world_seed, _CELL_TEMP, 0.0, 0.25)
    modules = tables.cell_values(table, scene.world_seed, _MODULE_TEMP, 0.0, 0.8)
    cells += tables.per_module(modules[::table.cells_across, ::table.cells_along], table)
    if scene.hot_cell_fraction > 0.0:
        rng = np.random.default_rng([scene.world_seed, table.ident, _HOT])
        hot = rng.random(cells.shape) < scene.hot_cell_fraction
        cells += hot * rng.uniform(4.0, 25.0, cells.shape).astype(np.float32)
    if scene.diode_fraction > 0.0:
        rng = np.random.default_rng([scene.world_seed, table.ident, _DIODE])
        third = max(1, table.cells_along // 3)
        for j in range(table.modules_across):
            for i in range(table.modules_along):
                if rng.random() >= scene.diode_fraction:
                    continue
                string = int(rng.integers(0, 3))
                rows = slice(j * table.cells_across, (j + 1) * table.cells_across)
                start = i * table.cells_along + min(string * third, table.cells_along - third)
                cells[rows, start:start + third] += float(rng.uniform(2.0, 6.0))
    return np.asarray(cells + np.float32(scene.ground_temp_c + scene.module_delta_k),
                      np.float32)


def thermal_table(table: tables.Table, tx: tables.TableTexels, scene: ViewScene,
                   ) -> FloatArray:
    """°C premultiplied by coverage: cells (and the backsheet between them) at their
    temperature, frames `frame_cooling_k` cooler, shaded ground in the gaps."""
    cell_t = tx.per_cell(cell_temperatures(table, scene), tx.across.module, tx.along.module)
    under = scene.ground_temp_c - 4.0
    cool = scene.frame_cooling_k
    cell_t += tx.separable(whole=under, module=-cool - under, inner=cool)
    return cell_t

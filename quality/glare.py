"""Sun glare: specular reflections that wash out part of a colour frame.

A pixel is glare-bright when every channel is near saturation (min channel ≥ 240 of
255), which also means low saturation: the sun is white. On PV frames that mask also
fires on white aluminium module frames, the gaps between modules and cells, and white
ground-control targets (about 2 % of the real RGB frame in `data/pv-images/`). Three
steps keep those out:

1. a morphological opening (5×5 ellipse at working resolution) removes structures
   thinner than about 5 px: frames, gaps and cell lines;
2. blobs smaller than `MIN_BLOB` of the frame are ignored (a glint smaller than a
   cell hides nothing);
3. a blob counts as glare only if it has a bloom all round: in the 2 px ring just
   outside it, 95 % of pixels must be at least `HALO_LEVEL` of full scale. A specular
   reflection of the sun is orders of magnitude brighter than the scene, so light
   spills into its surround in every direction (lens, sensor and panel glass) and the
   brightness falls off smoothly; a white frame, target or roof ends in a hard edge
   next to dark cells, black squares, grass or shadow on at least one side.

On generated frames the 5th-percentile ring brightness of real glare blobs is 0.68–0.94
of full scale, of white frames, targets and roofs 0.3–0.6 (the real frame's checker
target: 0.33).

Scores: `area`, the fraction of the frame covered by glare blobs, and `largest`, the
fraction covered by the biggest one.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

CORE_LEVEL = 240
HALO_LEVEL = 0.65
HALO_QUANTILE = 0.05
RING_PX = 2
MIN_BLOB = 0.0001
_OPEN = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (5, 5))
_RING = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * RING_PX + 1, 2 * RING_PX + 1))


@dataclass(frozen=True)
class Glare:
    area: float
    largest: float
    blobs: int


def _halo(grey: NDArray[np.float32], labels: NDArray[np.int32], label: int,
          box: tuple[int, int, int, int]) -> float:
    """Brightness (0–1) that 95 % of the thin ring just outside blob `label` exceeds."""
    x, y, w, h = box
    height, width = labels.shape
    x0, y0 = max(0, x - RING_PX), max(0, y - RING_PX)
    x1, y1 = min(width, x + w + RING_PX), min(height, y + h + RING_PX)
    blob = (labels[y0:y1, x0:x1] == label).astype(np.uint8)
    ring = cv2.subtract(cv2.dilate(blob, _RING), blob)
    values = grey[y0:y1, x0:x1][ring > 0]
    if values.size == 0:
        return 1.0
    return float(np.quantile(values, HALO_QUANTILE)) / 255.0


def measure(colour: NDArray[np.uint8], grey: NDArray[np.float32]) -> Glare:
    """Glare scores of a working-resolution colour image and its luminance."""
    darkest = cv2.min(cv2.min(colour[:, :, 0], colour[:, :, 1]), colour[:, :, 2])
    _, mask = cv2.threshold(darkest, CORE_LEVEL - 1, 255, cv2.THRESH_BINARY)
    mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, _OPEN)
    if cv2.countNonZero(mask) == 0:
        return Glare(0.0, 0.0, 0)
    count, found, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    labels = np.asarray(found, np.int32)
    total = float(mask.size)
    min_area = max(4, int(MIN_BLOB * total))
    covered, largest, blobs = 0, 0, 0
    for label in range(1, count):
        x, y, w, h, area = (int(v) for v in stats[label])
        if area < min_area or _halo(grey, labels, label, (x, y, w, h)) < HALO_LEVEL:
            continue
        covered += area
        largest = max(largest, area)
        blobs += 1
    return Glare(covered / total, largest / total, blobs)

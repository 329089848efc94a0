"""Capture-quality benchmarks, single-threaded OpenCV, all printed in one run.

* speed: ms per frame of `quality.assess` for 640×512 16-bit thermal (goal ≤ 2 ms) and
  4000×3000 RGB (goal ≤ 30 ms), against the variance of the Laplacian at full
  resolution measured in the same run; the synthetic renderers' ms per frame: the view
  renderer (`render_view`, real table geometry through a camera's homography) against the
  generic one (`render`) at the same sizes, up to a 5472×3648 RGB frame;
* accuracy: precision and recall (positive = rejected) of the default thresholds on
  generated labelled sets (≥ 500 frames per kind) spanning defect strengths, with
  recall per defect (goal: both ≥ 0.95); then false rejects and recall before -> after
  the tile-border fix (`bench.quality_sets`) on those sets, on 640×512 generated RGB
  frames, on views rendered from generated plants at random survey poses, and on pass
  views: shot where the example plants' coverage plans put their captures (goal: false
  rejects ≤ 1 % and recall ≥ 0.95 on the rendered and pass views);
* real frames from data/pv-images must pass, and the same frames blurred or glared in
  code at realistic strengths must fail (verdicts before and after the fix);
* evidence for the sharpness measure: AUC and best balanced accuracy of candidate
  measures on good vs blurred generated frames;
* evidence for the working resolution: accuracy and time of the chosen measure when
  2000×1500 frames are scored at long sides 500–2000 px.

`python -m bench bench_quality`; `PVSWARM_BENCH_QUICK=1` uses small sets.
"""

from __future__ import annotations

import functools
import itertools
import os
import statistics
import time
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray

import quality
from bench import quality_sets
from quality import frames, sharpness
from quality.calibrate import evaluate
from quality.io import read_frame
from quality.synth import Defects, optics, plants, render, render_view
from quality.synth.dataset import LabelledFrame, labelled_frames
from quality.synth.viewset import labelled_pass_views, labelled_views
from survey.camera import PRESETS

QUICK = bool(os.environ.get("PVSWARM_BENCH_QUICK"))
SET_SIZE = 60 if QUICK else 500
VIEW_SET_SIZE = 100 if QUICK else 1000
EVIDENCE_SIZE = 40 if QUICK else 200
PV_IMAGES = Path(os.environ.get("PVSWARM_PV_IMAGES",
                                Path(__file__).resolve().parents[1] / "data" / "pv-images"))
Grey = NDArray[np.float32]


def _ms(fn: Callable[[], object], repeats: int) -> float:
    fn()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times) * 1000.0


def _paired_ms(ours: Callable[[], object], base: Callable[[], object],
               repeats: int) -> tuple[float, float, float, float]:
    """Median and best ms of `ours` and `base`, timed in alternating blocks so that both
    see the same load on a shared machine (per-call alternation would let each evict the
    other's caches)."""
    block = max(1, repeats // 4)
    a: list[float] = []
    b: list[float] = []
    for _ in range(4):
        for fn, times in ((ours, a), (base, b)):
            fn()
            for _ in range(block):
                start = time.perf_counter()
                fn()
                times.append(time.perf_counter() - start)
    return (statistics.median(a) * 1e3, min(a) * 1e3, statistics.median(b) * 1e3,
            min(b) * 1e3)


def _laplacian_variance(frame: NDArray[np.generic]) -> float:
    grey = cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY) if frame.ndim == 3 else frame
    _, dev = cv2.meanStdDev(cv2.Laplacian(grey, cv2.CV_32F))
    return float(dev[0, 0]) ** 2


def speed() -> None:
    print("speed (ms per frame, 1 OpenCV thread; median and best of the repeats, timed in "
          "alternating blocks with the baseline)")
    thermal = render("thermal", 640, 512, seed=1)
    small = render("rgb", 1000, 750, seed=1)
    big = np.ascontiguousarray(cv2.resize(small, (4000, 3000), interpolation=cv2.INTER_CUBIC))
    big = optics.srgb_encode(optics.add_noise(optics.srgb_decode(big), 0.004,
                                              np.random.default_rng(1)))
    for name, frame, kind, goal, repeats in (
        ("thermal 640x512 uint16", thermal, "thermal", 2.0, 300),
        ("rgb 4000x3000 uint8", big, "rgb", 30.0, 30),
    ):
        ours, ours_best, base, base_best = _paired_ms(
            functools.partial(quality.assess, frame, kind),
            functools.partial(_laplacian_variance, frame), repeats)
        verdict = "meets" if ours <= goal else "MISSES"
        print(f"  assess {name:22s} median {ours:6.2f} ms, best {ours_best:6.2f} "
              f"(goal <= {goal:g} ms: {verdict});  baseline variance of Laplacian at full "
              f"resolution median {base:6.2f}, best {base_best:6.2f};  ratio {ours / base:4.2f}x")
    render_speed()


def _thread_ms(fn: Callable[[], object], repeats: int) -> tuple[float, float]:
    """Median wall and thread-CPU ms of `fn` (CPU time is what a loaded machine does not
    inflate: OpenCV runs on this one thread)."""
    fn()
    wall, cpu = [], []
    for _ in range(repeats):
        w, c = time.perf_counter(), time.thread_time()
        fn()
        cpu.append(time.thread_time() - c)
        wall.append(time.perf_counter() - w)
    return statistics.median(wall) * 1e3, statistics.median(cpu) * 1e3


def render_speed() -> None:
    plant = plants.fixed_tilt(np.random.default_rng(3))
    cases = (
        ("thermal 640x512", quality_sets.CAMERAS["thermal"], 32.5, 30),
        ("rgb 640x512", quality_sets.CAMERAS["rgb"], 32.5, 30),
        ("rgb 5472x3648 at 1 cm/px", PRESETS["rgb-20mp"], 36.7, 3),
        ("rgb 5472x3648 at 3 cm/px", PRESETS["rgb-20mp"], 110.0, 3),
    )
    print("  view renderer (render_view) over a ~2 ha fixed-tilt plant, wall / thread CPU; "
          "baseline: the generic generator (render) at the same size")
    for name, camera, altitude, repeats in cases:
        project = quality_sets.projector(camera)
        h = project(east_m=3.0, north_m=-2.0, up_m=altitude, heading_deg=92.0,
                    pitch_deg=-87.0, roll_deg=0.5)
        size = (camera.width_px, camera.height_px)
        seeds = itertools.count()

        def view(h: NDArray[np.float64] = h, size: tuple[int, int] = size,
                 kind: str = camera.kind, seeds: itertools.count[int] = seeds) -> object:
            return render_view(h, size, plant.tables, kind, seed=next(seeds))  # type: ignore[arg-type]

        def generic(size: tuple[int, int] = size, kind: str = camera.kind,
                    seeds: itertools.count[int] = seeds) -> object:
            return render(kind, *size, seed=next(seeds))  # type: ignore[arg-type]

        ours = _thread_ms(view, repeats)
        base = _thread_ms(generic, max(1, repeats // 3)) if not QUICK or repeats > 3 else None
        line = f"  render_view {name:25s} {ours[0]:8.1f} / {ours[1]:7.1f} ms"
        if base is not None:
            line += (f";  render {base[0]:8.1f} / {base[1]:7.1f} ms;  "
                     f"ratio {ours[1] / base[1]:4.2f}x (CPU)")
        print(line)


def accuracy() -> None:
    print("\naccuracy of the default thresholds on generated labelled sets "
          "(positive = rejected; goal precision and recall >= 0.95)")
    generic: dict[str, list[LabelledFrame]] = {}
    for kind in ("rgb", "thermal"):
        started = time.perf_counter()
        items = list(labelled_frames(kind, SET_SIZE, seed=2024))  # type: ignore[arg-type]
        generic[kind] = items
        scores = [quality.scores_of(it.frame, it.kind) for it in items]
        c = evaluate(scores, [it.ok for it in items], quality.defaults(kind))
        good = sum(it.ok for it in items)
        print(f"  {kind:7s} {len(items)} frames ({good} good, {len(items) - good} bad): "
              f"precision {c.precision:.3f}  recall {c.recall:.3f}  "
              f"(false rejects {c.false_reject}, misses {c.false_accept})  "
              f"[{time.perf_counter() - started:.0f} s]")
        t = quality.defaults(kind)
        for defect in sorted({it.defect for it in items if not it.ok}):
            picked = [(s, it) for s, it in zip(scores, items, strict=True) if it.defect == defect]
            caught = sum(bool(t.violations(s)) for s, _ in picked)
            strengths = [it.strength for _, it in picked]
            print(f"      {defect:18s} recall {caught / len(picked):.3f} ({caught}/{len(picked)})"
                  f"  strengths {min(strengths):.3g}..{max(strengths):.3g}")
    print("\ntile-border fix: false-reject rate (good frames) and recall (bad frames), "
          "before -> after (goal on rendered and pass views: <= 0.01 and >= 0.95)")
    for kind in ("rgb", "thermal"):
        judged, seconds = quality_sets.timed(generic[kind])
        quality_sets.report(f"generated {kind}, sizes as above", judged, seconds)
    judged, seconds = quality_sets.timed(labelled_frames("rgb", SET_SIZE, seed=2025,
                                                         sizes=((640, 512),)))
    quality_sets.report("generated rgb 640x512", judged, seconds)
    for kind in ("rgb", "thermal"):
        camera = quality_sets.CAMERAS[kind]
        views = labelled_views(kind, VIEW_SET_SIZE, quality_sets.projector(camera),  # type: ignore[arg-type]
                               (camera.width_px, camera.height_px),
                               altitudes_m=quality_sets.ALTITUDES_M, seed=2026)
        judged, seconds = quality_sets.timed(views)
        quality_sets.report(f"rendered views {kind} 640x512 ({camera.name} optics, "
                            f"{quality_sets.ALTITUDES_M[0]:g}-{quality_sets.ALTITUDES_M[1]:g} m)",
                            judged, seconds)
    plans = quality_sets.pass_plans()
    for kind, yaw in itertools.product(("rgb", "thermal"), quality_sets.PASS_YAW_ERRORS_DEG):
        camera = quality_sets.CAMERAS[kind]
        views = labelled_pass_views(kind, VIEW_SET_SIZE, quality_sets.projector(camera),  # type: ignore[arg-type]
                                    (camera.width_px, camera.height_px), plans, seed=2027,
                                    yaw_deg=yaw)
        judged, seconds = quality_sets.timed(views)
        held = "heading held" if yaw == 0 else f"heading +-{yaw:g} deg"
        quality_sets.report(f"pass views {kind} 640x512 ({camera.name} optics, example "
                            f"plants at {quality_sets.PASS_GSD_M * 100:g} cm/px, +-1 m, {held})",
                            judged, seconds)


def _real_cases() -> list[tuple[str, NDArray[np.generic], str, bool]]:
    cases: list[tuple[str, NDArray[np.generic], str, bool]] = []
    rgb_path = PV_IMAGES / "rgb" / "quadcropper_rgb_000000.jpg"
    if rgb_path.is_file():
        rgb = read_frame(rgb_path).pixels
        px = rgb.shape[1] / frames.RGB_WORKING_PX

        def lin(f: Callable[[optics.FloatImage], optics.FloatImage]) -> NDArray[np.uint8]:
            return optics.srgb_encode(f(optics.srgb_decode(np.asarray(rgb, np.uint8))))

        cases += [
            ("rgb as captured", rgb, "rgb", True),
            ("rgb motion 8 px horizontal", lin(lambda x: optics.motion_blur(x, 8 * px, 0)),
             "rgb", False),
            ("rgb motion 8 px vertical", lin(lambda x: optics.motion_blur(x, 8 * px, 90)),
             "rgb", False),
            ("rgb defocus 3 px", lin(lambda x: optics.defocus(x, 3 * px)), "rgb", False),
            ("rgb glare r=0.02 I=3", lin(lambda x: optics.add_glare(x, 0.45, 0.25, 0.02, 3)),
             "rgb", False),
            ("rgb glare r=0.03 I=4", lin(lambda x: optics.add_glare(x, 0.3, 0.6, 0.03, 4)),
             "rgb", False),
        ]
    for name in ("quadcropper_ir_000000.tiff",
                 "rentadrone_DJI_20220902151742_0028_T_raw16_DERIVED.tiff",
                 "rentadrone_DJI_20220902151742_0028_T.JPG"):
        path = PV_IMAGES / "thermal" / name
        if not path.is_file():
            continue
        counts = read_frame(path).pixels
        top = float(np.iinfo(counts.dtype).max)

        def blur(f: Callable[[optics.FloatImage], optics.FloatImage],
                 c: NDArray[np.generic] = counts, top: float = top) -> NDArray[np.generic]:
            return np.clip(np.rint(f(c.astype(np.float32))), 0, top).astype(c.dtype)

        short = name.split("_DJI")[0].split("_ir")[0] + ("-8bit" if name.endswith("JPG") else "")
        along = 12 if name.endswith("JPG") else 8  # the 8-bit preview is sharpened in camera
        cases += [
            (f"{short} as captured", counts, "thermal", True),
            (f"{short} motion {along} px horizontal",
             blur(lambda x, n=along: optics.motion_blur(x, n, 0)), "thermal", False),
            (f"{short} motion 8 px vertical", blur(lambda x: optics.motion_blur(x, 8, 90)),
             "thermal", False),
            (f"{short} defocus 4 px", blur(lambda x: optics.defocus(x, 4)), "thermal", False),
        ]
    return cases


def real_frames() -> None:
    print(f"\nreal frames ({PV_IMAGES})")
    cases = _real_cases()
    if not cases:
        print("  (not found; skipped)")
        return
    right = 0
    judged = quality_sets.judge(LabelledFrame(frame, kind, should_pass, "", 0.0, 0)  # type: ignore[arg-type]
                                for _, frame, kind, should_pass in cases)
    for (name, frame, kind, should_pass), verdicts in zip(cases, judged, strict=True):
        report = quality.assess(frame, kind)  # type: ignore[arg-type]
        correct = report.ok == should_pass
        right += correct
        verdict = "pass" if report.ok else "fail"
        before = "fail" if verdicts.before else "pass"
        why = "; ".join(report.reasons) or f"sharpness {report.scores['sharpness']:.2f}"
        print(f"  {'ok ' if correct else 'BAD'} {name:40s} {verdict} (before: {before}; must "
              f"{'pass' if should_pass else 'fail'})  {why}")
    print(f"  {right}/{len(cases)} verdicts as required")


# --- candidate sharpness measures (evidence only; the product uses quality.sharpness) ---

def _span(g: Grey) -> float:
    lo, hi = np.percentile(g[::2, ::2], [1, 99])
    return max(float(hi - lo), 1e-6)


def _lapvar(g: Grey) -> float:
    return float(cv2.Laplacian(g, cv2.CV_32F).var()) / _span(g) ** 2


def _lapvar_denoised(g: Grey) -> float:
    return float(cv2.Laplacian(sharpness.smooth(g), cv2.CV_32F).var()) / _span(g) ** 2


def _tenengrad(g: Grey) -> float:
    b = sharpness.smooth(g)
    gx, gy = cv2.Sobel(b, cv2.CV_32F, 1, 0), cv2.Sobel(b, cv2.CV_32F, 0, 1)
    return float(np.mean(gx * gx + gy * gy)) / _span(g) ** 2


def _hf_energy(g: Grey) -> float:
    b1, b3 = cv2.GaussianBlur(g, (0, 0), 1.0), cv2.GaussianBlur(g, (0, 0), 3.0)
    return float(np.mean((b1 - b3) ** 2)) / max(float(g.var()), 1e-9)


def _isotropic_ratio(g: Grey, rows: int, cols: int) -> float:
    b1 = sharpness.smooth(g)
    b2 = cv2.GaussianBlur(b1, (0, 0), np.sqrt(3.0))
    energies = []
    for b in (b1, b2):
        gx, gy = cv2.Sobel(b, cv2.CV_32F, 1, 0), cv2.Sobel(b, cv2.CV_32F, 0, 1)
        energies.append(cv2.resize(gx * gx + gy * gy, (cols, rows), interpolation=cv2.INTER_AREA))
    e1, e2 = energies
    valid = e2 >= 0.05 * e2.max()
    score = 1.0 - np.sqrt(e2[valid] / np.maximum(e1[valid], 1e-30))
    return float(np.quantile(score, 0.25))


CANDIDATES: dict[str, Callable[[Grey], float]] = {
    "variance of Laplacian (contrast-normalised)": _lapvar,
    "Laplacian variance after sigma-1 denoise": _lapvar_denoised,
    "Tenengrad after denoise": _tenengrad,
    "high-frequency energy fraction": _hf_energy,
    "energy ratio, isotropic, whole frame": lambda g: _isotropic_ratio(g, 1, 1),
    "energy ratio, isotropic, tiles": lambda g: _isotropic_ratio(g, *sharpness.tile_grid(*g.shape)),
    "energy ratio, directional, tiles (chosen)": lambda g: sharpness.measure(g).score,
}


def _thermal_chosen(g: Grey) -> float:
    """The chosen measure as the verdict runs it on thermal frames (their own tile floor)."""
    return sharpness.measure(g, min_tile_energy=sharpness.MIN_TILE_ENERGY_THERMAL).score


def _auc_and_accuracy(good: list[float], bad: list[float]) -> tuple[float, float]:
    g, b = np.asarray(good), np.asarray(bad)
    auc = float(np.mean(g[:, None] > b[None, :]) + 0.5 * np.mean(g[:, None] == b[None, :]))
    best = max((np.mean(g >= t) + np.mean(b < t)) / 2 for t in np.unique(np.r_[g, b]))
    return auc, float(best)


def measure_evidence() -> None:
    print("\nsharpness measures: AUC / best balanced accuracy, good vs blurred generated "
          "frames (motion >= 6 px, defocus >= 3 px, half-frame smear >= 8 px)")
    blur = {"motion_px", "defocus_px", "partial_motion_px"}
    sets = {}
    for kind in ("rgb", "thermal"):
        items = [it for it in labelled_frames(kind, EVIDENCE_SIZE, seed=77)  # type: ignore[arg-type]
                 if it.ok or it.defect in blur]
        # copies: the working image is a per-thread scratch buffer
        sets[kind] = [(frames.working(it.frame, it.kind).grey.copy(), it.ok) for it in items]
    print(f"  {'measure':45s} {'rgb':>13s} {'thermal':>13s}")
    for name, fn in CANDIDATES.items():
        cells = []
        for kind in ("rgb", "thermal"):
            measure = _thermal_chosen if kind == "thermal" and "chosen" in name else fn
            scored = [(measure(g), ok) for g, ok in sets[kind]]
            auc, acc = _auc_and_accuracy([s for s, ok in scored if ok],
                                         [s for s, ok in scored if not ok])
            cells.append(f"{auc:.3f}/{acc:.3f}")
        print(f"  {name:45s} {cells[0]:>13s} {cells[1]:>13s}")


def _score_at(frame: NDArray[np.generic], side: int) -> float:
    return sharpness.measure(frames.working(frame, "rgb", long_side=side).grey).score


def resolution_evidence() -> None:
    print("\nworking resolution (rgb 2000x1500 frames; blur strengths in 1000-px units): "
          "balanced accuracy at the best threshold, ms per frame")
    n = 12 if QUICK else 40
    rng = np.random.default_rng(5)
    items = []
    for i in range(n):
        bad = i % 2 == 1
        motion = float(rng.uniform(6, 12) if bad else rng.uniform(0, 2)) * 2
        d = Defects(motion_px=motion, motion_angle_deg=float(rng.uniform(0, 180)))
        items.append((render("rgb", 2000, 1500, seed=900 + i, defects=d), not bad))
    for side in (500, 750, 1000, 1500, 2000):
        scored = []
        for frame, ok in items:
            w = frames.working(np.asarray(frame), "rgb", long_side=side)
            scored.append((sharpness.measure(w.grey).score, ok))
        _, acc = _auc_and_accuracy([s for s, ok in scored if ok], [s for s, ok in scored if not ok])
        took = _ms(functools.partial(_score_at, np.asarray(items[0][0]), side), 10)
        print(f"  long side {side:5d} px: accuracy {acc:.3f}   {took:6.2f} ms")


def main() -> None:
    cv2.setNumThreads(1)
    speed()
    accuracy()
    real_frames()
    measure_evidence()
    resolution_evidence()


if __name__ == "__main__":
    main()

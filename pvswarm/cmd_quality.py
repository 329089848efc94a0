"""`pvswarm quality check|calibrate`: judge capture files, or propose thresholds."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

if TYPE_CHECKING:
    from quality import Kind, QualityReport, Thresholds
    from quality.io import Frame

    KindOrAuto = Kind | Literal["auto"]

KIND_CHOICES = ("auto", "rgb", "thermal")


def add_parser(subparsers: Any) -> None:
    parser = subparsers.add_parser(
        "quality", help="capture quality: check images, calibrate thresholds",
        description="Score captures for blur, sun glare and exposure.")
    sub = parser.add_subparsers(dest="quality_command", metavar="ACTION", required=True)

    check = sub.add_parser(
        "check", help="judge image files (JPEG, PNG, TIFF incl. 16-bit)",
        description="Print one verdict per image. Exit 0 if all pass, 1 if any is "
                    "rejected, 2 on usage or read errors (the other images are still "
                    "checked).")
    check.add_argument("images", nargs="+", metavar="IMAGE")
    check.add_argument("--kind", choices=KIND_CHOICES, default="auto",
                       help="frame kind (auto: single-channel images are thermal)")
    check.add_argument("--json", action="store_true",
                       help="one JSON object per line: path, ok, kind, scores, reasons")
    check.add_argument("--thresholds", metavar="FILE.toml",
                       help="TOML with [quality.rgb] / [quality.thermal] tables "
                            "(the agent config or `calibrate` output)")
    check.set_defaults(handler=_check)

    calibrate = sub.add_parser(
        "calibrate", help="propose thresholds from good and bad example images",
        description="Score labelled examples, search thresholds that separate them, "
                    "print precision/recall (positive = rejected) and the TOML table.")
    calibrate.add_argument("good_dir", metavar="GOOD_DIR")
    calibrate.add_argument("bad_dir", metavar="BAD_DIR")
    calibrate.add_argument("--kind", choices=KIND_CHOICES, default="auto",
                           help="frame kind (auto: that of the first readable image)")
    calibrate.add_argument("--thresholds", metavar="FILE.toml",
                           help="start from these thresholds instead of the defaults")
    calibrate.add_argument("--json", action="store_true", help="print one JSON object")
    calibrate.set_defaults(handler=_calibrate)


def _error(command: str, message: str) -> None:
    sys.stderr.write(f"pvswarm quality {command}: {message}\n")


def _quiet_opencv() -> None:
    """Our messages name the file and the problem; OpenCV's chatter would only repeat them
    less clearly (what its decoders say while reading a file is in that file's verdict)."""
    import cv2

    cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_SILENT)


def _unusable() -> tuple[type[BaseException], ...]:
    """What one file may raise without stopping a batch: its reason is reported instead."""
    import cv2

    from quality.io import ImageReadError

    return (ImageReadError, ValueError, MemoryError, cv2.error)


def _load_thresholds(path: str | None, kind: str) -> Thresholds:
    """Thresholds of `kind` from a TOML file's [quality.KIND] table, else the defaults."""
    import quality
    from agent.config import read_toml

    if path is None:
        return quality.defaults(kind)
    document = read_toml(Path(path))  # ConfigError (a ValueError) names the file
    tables = document.get("quality", {})
    table = tables.get(kind, {}) if isinstance(tables, dict) else None
    if not isinstance(table, dict):
        raise ValueError(f"{path}: quality.{kind} must be a table")
    try:
        return quality.from_mapping(kind, table)
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from None


def _summary(report: QualityReport) -> str:
    s = report.scores
    if report.kind == "rgb":
        return (f"sharpness {s['sharpness']:.2f}  glare {s['glare_area']:.2%}  "
                f"brightness {s['brightness']:.2f}")
    return f"sharpness {s['sharpness']:.2f}  dynamic range {s['dynamic_range']:.0f}"


def _check(args: argparse.Namespace) -> int:
    import quality
    from quality.io import read_frame

    _quiet_opencv()
    thresholds: dict[str, Thresholds] = {}
    try:
        for kind in ("rgb", "thermal"):
            thresholds[kind] = _load_thresholds(args.thresholds, kind)
    except ValueError as exc:
        _error("check", str(exc))
        return 2
    rejected = failed = 0
    unusable = _unusable()
    for path in args.images:
        try:
            frame = read_frame(path, args.kind)
            report = quality.assess(frame.pixels, frame.kind, thresholds[frame.kind])
        except unusable as exc:
            failed += 1
            message = str(exc) if str(exc).startswith(str(path)) else f"{path}: {exc}"
            _error("check", message)
            if args.json:
                print(json.dumps({"path": path, "ok": False, "error": message,
                                  "scores": {}, "reasons": []}), flush=True)
            continue
        rejected += not report.ok
        said = f"  (decoder: {'; '.join(frame.warnings)})" if frame.warnings else ""
        if args.json:
            print(json.dumps({"path": path, **report.to_dict(),
                              "warnings": list(frame.warnings)}), flush=True)
        elif report.ok:
            print(f"ok      {report.kind:7s} {path}  {_summary(report)}{said}", flush=True)
        else:
            print(f"REJECT  {report.kind:7s} {path}  {'; '.join(report.reasons)}{said}",
                  flush=True)
    if not args.json and len(args.images) > 1:
        accepted = len(args.images) - rejected - failed
        print(f"{len(args.images)} images: {accepted} accepted, {rejected} rejected, "
              f"{failed} unreadable")
    return 2 if failed else (1 if rejected else 0)


def _scored(paths: Sequence[Path],
            kind: KindOrAuto) -> tuple[list[dict[str, float]], KindOrAuto, int]:
    """Scores of every readable image of `kind` ('auto': the first one's), and skips."""
    import quality
    from quality.io import read_frame

    scores: list[dict[str, float]] = []
    skipped = 0
    chosen = kind
    unusable = _unusable()
    for path in paths:
        try:
            frame: Frame = read_frame(path, chosen)
            if chosen == "auto":
                chosen = frame.kind
            elif frame.kind != chosen:
                raise ValueError(f"{path}: a {frame.kind} image among {chosen} ones")
            scores.append(quality.scores_of(frame.pixels, frame.kind))
        except unusable as exc:
            skipped += 1
            _error("calibrate", f"skipped {exc}")
    return scores, chosen, skipped


def _confusion_dict(c: Any) -> dict[str, float]:
    return {"precision": round(c.precision, 4), "recall": round(c.recall, 4),
            "false_rejects": c.false_reject, "misses": c.false_accept}


def _calibrate(args: argparse.Namespace) -> int:
    from quality.calibrate import propose
    from quality.io import ImageReadError, image_files

    _quiet_opencv()
    try:
        good_paths, bad_paths = image_files(args.good_dir), image_files(args.bad_dir)
    except ImageReadError as exc:
        _error("calibrate", str(exc))
        return 2
    good, kind, skipped_good = _scored(good_paths, args.kind)
    bad, kind, skipped_bad = _scored(bad_paths, kind)
    if not good or not bad:
        _error("calibrate", f"need readable images in both directories "
                            f"(good: {len(good)}, bad: {len(bad)})")
        return 2
    try:
        start = _load_thresholds(args.thresholds, kind)
    except ValueError as exc:
        _error("calibrate", str(exc))
        return 2
    result = propose(good + bad, [True] * len(good) + [False] * len(bad), start)
    if args.json:
        print(json.dumps({
            "kind": kind, "good": len(good), "bad": len(bad),
            "skipped": skipped_good + skipped_bad,
            "current": _confusion_dict(result.before),
            "proposed": _confusion_dict(result.after),
            "thresholds": result.thresholds.as_mapping(),
        }))
        return 0
    before, after = _confusion_dict(result.before), _confusion_dict(result.after)
    print(f"{kind} thresholds from {len(good)} good and {len(bad)} bad images"
          + (f" ({skipped_good + skipped_bad} skipped)" if skipped_good + skipped_bad else ""))
    for name, c in (("current ", before), ("proposed", after)):
        print(f"  {name}: precision {c['precision']:.3f}  recall {c['recall']:.3f}  "
              f"(false rejects {c['false_rejects']}, misses {c['misses']})")
    print("  (positive = rejected: precision = rejected frames that are bad, "
          "recall = bad frames rejected)\n")
    print(result.thresholds.to_toml(), end="")
    return 0

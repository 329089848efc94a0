"""Typed per-kind thresholds: documented defaults, config tables, clear errors."""

from __future__ import annotations

import tomllib

import pytest

import quality
from quality import RgbThresholds, ThermalThresholds


def test_defaults_are_the_documented_values() -> None:
    assert quality.defaults("rgb") == RgbThresholds()
    assert quality.defaults("thermal") == ThermalThresholds()
    assert RgbThresholds().min_brightness < RgbThresholds().max_brightness


def test_a_table_overrides_only_the_keys_it_names() -> None:
    t = RgbThresholds.from_mapping({"min_sharpness": 0.7, "max_glare_area": 0.01})
    assert (t.min_sharpness, t.max_glare_area) == (0.7, 0.01)
    assert t.max_brightness == RgbThresholds().max_brightness
    assert quality.from_mapping("thermal", {}) == ThermalThresholds()
    assert quality.from_mapping("thermal", {"min_dynamic_range": 8}).min_dynamic_range == 8.0


@pytest.mark.parametrize(
    ("kind", "table", "message"),
    [
        ("rgb", {"min_sharpnes": 0.5}, r"quality\.rgb\.min_sharpnes: unknown threshold"),
        ("thermal", {"max_glare_area": 0.1}, r"quality\.thermal\.max_glare_area: unknown"),
        ("rgb", {"min_sharpness": "high"}, r"quality\.rgb\.min_sharpness: expected a number"),
        ("rgb", {"min_sharpness": True}, r"min_sharpness: expected a number"),
        ("rgb", {"max_glare_area": 1.5}, r"max_glare_area: 1\.5 is outside 0\.\.1"),
        ("thermal", {"min_sharpness": -0.1}, r"min_sharpness: -0\.1 is outside"),
        ("thermal", {"min_dynamic_range": float("nan")}, r"min_dynamic_range: nan"),
        ("rgb", {"min_brightness": 0.7, "max_brightness": 0.6}, r"min_brightness 0\.7 must be"),
    ],
)
def test_a_bad_table_raises_value_error_naming_the_key(kind: str, table: dict[str, object],
                                                       message: str) -> None:
    with pytest.raises(ValueError, match=message):
        quality.from_mapping(kind, table)


def test_a_table_that_is_not_a_mapping_is_refused() -> None:
    with pytest.raises(ValueError, match="expected a table"):
        RgbThresholds.from_mapping([("min_sharpness", 0.5)])  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="kind"):
        quality.from_mapping("uv", {})


@pytest.mark.parametrize("kind", ["rgb", "thermal"])
def test_the_toml_table_reads_back_to_the_same_thresholds(kind: str) -> None:
    t = quality.from_mapping(kind, {"min_sharpness": 0.612345})
    document = tomllib.loads(t.to_toml())
    assert quality.from_mapping(kind, document["quality"][kind]) == t


def test_stricter_thresholds_change_the_verdict() -> None:
    from quality.synth import render

    frame = render("thermal", 640, 512, seed=3)
    assert quality.assess(frame, "thermal").ok
    strict = ThermalThresholds.from_mapping({"min_sharpness": 0.99})
    report = quality.assess(frame, "thermal", strict)
    assert not report.ok
    assert report.reasons[0].endswith("< 0.99")

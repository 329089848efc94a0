"""A frame's metadata as photogrammetry and PV-analysis tools read it, built from its sidecar.

EXIF (written by Pillow): GPS latitude/longitude/altitude with their refs as rationals
(1e-6 arc-second, millimetre), GPS date and time stamps, DateTimeOriginal with sub-seconds
and a +00:00 offset (capture times are UTC), Make/Model, the focal length, its 35 mm
equivalent (by the diagonal, the CIPA convention) and the focal-plane resolution (pixels
per centimetre, so the sensor size is exact), and the image size. XMP: DJI's `drone-dji`
attitude and altitude attributes, formatted as DJI writes them (signed, two decimals),
which OpenDroneMap and PV tools read. A value the sidecar does not hold is left out, never
invented; the GPS altitude is above sea level when known, else above the home point
(`Sidecar.gps_altitude_m`).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from datetime import UTC, datetime
from typing import Any

from PIL import ExifTags
from PIL.TiffImagePlugin import IFDRational

from agent.capture.sidecar import Sidecar

DJI_NAMESPACE = "http://www.dji.com/drone-dji/1.0/"
DJI_PREFIX = "drone-dji"
RDF_NAMESPACE = "http://www.w3.org/1999/02/22-rdf-syntax-ns#"
XMP_META_NAMESPACE = "adobe:ns:meta/"
XMP_PACKET_ID = "W5M0MpCehiHzreSzNTczkc9d"
"""The fixed id every XMP packet wrapper carries (XMP specification part 1)."""
SOFTWARE = "pvswarm"
EXIF_VERSION = b"0232"
GPS_VERSION = b"\x02\x03\x00\x00"
GPS_DATUM = "WGS-84"
MICRO_ARCSEC_PER_DEGREE = 3600 * 1_000_000
MILLIMETRES_PER_METRE = 1000
MILLIS_PER_SECOND = 1000
FULL_FRAME_DIAGONAL_MM = math.hypot(36.0, 24.0)
FOCAL_PLANE_UNIT_CM = 3
MICRONS_PER_CM = 10_000
ABOVE_SEA_LEVEL, BELOW_SEA_LEVEL = b"\x00", b"\x01"
RATIONAL_SCALE = 1000

ET.register_namespace("x", XMP_META_NAMESPACE)
ET.register_namespace("rdf", RDF_NAMESPACE)
ET.register_namespace(DJI_PREFIX, DJI_NAMESPACE)


@dataclass(frozen=True)
class FrameTags:
    """The three tag sets of a frame: IFD0, the Exif sub-IFD and the GPS sub-IFD (tag number
    to value, as Pillow writes them), and the XMP packet."""

    ifd0: dict[int, Any]
    exif: dict[int, Any]
    gps: dict[int, Any]
    xmp: bytes


def dms(degrees: float) -> tuple[IFDRational, IFDRational, IFDRational]:
    """|degrees| as EXIF's degrees, minutes, seconds rationals (seconds to 1e-6″, ~30 µm)."""
    total = round(abs(degrees) * MICRO_ARCSEC_PER_DEGREE)
    whole, rest = divmod(total, MICRO_ARCSEC_PER_DEGREE)
    minutes, micro = divmod(rest, 60 * 1_000_000)
    return IFDRational(whole, 1), IFDRational(minutes, 1), IFDRational(micro, 1_000_000)


def dji_number(value: float) -> str:
    """A DJI XMP number: signed, two decimals ("+32.50", "-90.00")."""
    return f"{value:+.2f}"


def dji_yaw(compass_deg: float) -> float:
    """A compass heading in DJI's range, [-180, 180)."""
    return (compass_deg + 180.0) % 360.0 - 180.0


def _utc(at: float) -> tuple[datetime, int]:
    """(the whole UTC second, milliseconds) of an epoch time, rounded to the millisecond."""
    millis = round(at * MILLIS_PER_SECOND)
    seconds, ms = divmod(millis, MILLIS_PER_SECOND)
    return datetime.fromtimestamp(seconds, UTC), ms


def focal_35mm(width_px: int, height_px: int, pixel_pitch_um: float, focal_mm: float) -> int:
    """The 35 mm equivalent focal length (by the sensor's diagonal), whole millimetres."""
    diagonal_mm = math.hypot(width_px, height_px) * pixel_pitch_um / 1000.0
    return max(1, min(65535, round(focal_mm * FULL_FRAME_DIAGONAL_MM / diagonal_mm)))


def _rational(value: float) -> IFDRational:
    return IFDRational(round(value * RATIONAL_SCALE), RATIONAL_SCALE)


def xmp_packet(sidecar: Sidecar) -> bytes:
    """The XMP packet: one rdf:Description with the drone-dji attributes the sidecar holds."""
    values = {
        "AbsoluteAltitude": sidecar.abs_alt_m,
        "RelativeAltitude": sidecar.rel_alt_m,
        "GimbalRollDegree": sidecar.gimbal_roll_deg,
        "GimbalYawDegree": None if sidecar.gimbal_yaw_deg is None
        else dji_yaw(sidecar.gimbal_yaw_deg),
        "GimbalPitchDegree": sidecar.gimbal_pitch_deg,
        "FlightRollDegree": sidecar.flight_roll_deg,
        "FlightYawDegree": None if sidecar.flight_yaw_deg is None
        else dji_yaw(sidecar.flight_yaw_deg),
        "FlightPitchDegree": sidecar.flight_pitch_deg,
    }
    meta = ET.Element(f"{{{XMP_META_NAMESPACE}}}xmpmeta")
    rdf = ET.SubElement(meta, f"{{{RDF_NAMESPACE}}}RDF")
    attributes = {f"{{{RDF_NAMESPACE}}}about": ""}
    attributes.update({f"{{{DJI_NAMESPACE}}}{name}": dji_number(value)
                       for name, value in values.items() if value is not None})
    ET.SubElement(rdf, f"{{{RDF_NAMESPACE}}}Description", attributes)
    body = ET.tostring(meta, encoding="unicode")
    return (f'<?xpacket begin="\ufeff" id="{XMP_PACKET_ID}"?>{body}<?xpacket end="w"?>'
            .encode())


def frame_tags(sidecar: Sidecar, width_px: int, height_px: int) -> FrameTags:
    """Every tag of a frame of `width_px` x `height_px` pixels described by `sidecar`."""
    base, exif_ids, gps_ids = ExifTags.Base, ExifTags.Base, ExifTags.GPS
    when, millis = _utc(sidecar.at)
    stamp = when.strftime("%Y:%m:%d %H:%M:%S")
    subsec = f"{millis:03d}"
    camera = sidecar.camera
    ifd0: dict[int, Any] = {base.Software: SOFTWARE, base.DateTime: stamp,
                            base.Orientation: 1}
    if camera is not None:
        ifd0[base.Make] = camera.make or SOFTWARE
        ifd0[base.Model] = camera.model or camera.name
    exif: dict[int, Any] = {
        exif_ids.ExifVersion: EXIF_VERSION,
        exif_ids.DateTimeOriginal: stamp, exif_ids.DateTimeDigitized: stamp,
        exif_ids.SubsecTimeOriginal: subsec, exif_ids.SubsecTimeDigitized: subsec,
        exif_ids.OffsetTimeOriginal: "+00:00", exif_ids.OffsetTimeDigitized: "+00:00",
        exif_ids.ExifImageWidth: width_px, exif_ids.ExifImageHeight: height_px,
    }
    if camera is not None:
        per_cm = MICRONS_PER_CM / camera.pixel_pitch_um
        exif.update({
            exif_ids.FocalLength: _rational(camera.focal_mm),
            exif_ids.FocalLengthIn35mmFilm: focal_35mm(
                camera.width_px, camera.height_px, camera.pixel_pitch_um, camera.focal_mm),
            exif_ids.FocalPlaneXResolution: _rational(per_cm),
            exif_ids.FocalPlaneYResolution: _rational(per_cm),
            exif_ids.FocalPlaneResolutionUnit: FOCAL_PLANE_UNIT_CM,
        })
    altitude = sidecar.gps_altitude_m
    gps: dict[int, Any] = {
        gps_ids.GPSVersionID: GPS_VERSION,
        gps_ids.GPSLatitudeRef: "N" if sidecar.lat >= 0 else "S",
        gps_ids.GPSLatitude: dms(sidecar.lat),
        gps_ids.GPSLongitudeRef: "E" if sidecar.lon >= 0 else "W",
        gps_ids.GPSLongitude: dms(sidecar.lon),
        gps_ids.GPSAltitudeRef: ABOVE_SEA_LEVEL if altitude >= 0 else BELOW_SEA_LEVEL,
        gps_ids.GPSAltitude: IFDRational(round(abs(altitude) * MILLIMETRES_PER_METRE),
                                         MILLIMETRES_PER_METRE),
        gps_ids.GPSTimeStamp: (IFDRational(when.hour, 1), IFDRational(when.minute, 1),
                               IFDRational(when.second * MILLIS_PER_SECOND + millis,
                                           MILLIS_PER_SECOND)),
        gps_ids.GPSDateStamp: when.strftime("%Y:%m:%d"),
        gps_ids.GPSMapDatum: GPS_DATUM,
    }
    return FrameTags(ifd0, exif, gps, xmp_packet(sidecar))

"""The typed report of :func:`~dexavatar.video.fit_video.fit_video` (``report.json``).

:class:`VideoReport` holds what ``report.json`` holds, one field a key, with small dataclasses
where the file nests a fixed set of keys; the sections whose keys come from other modules (the
Hand Decision Maker's verdict, the tilt summary, the hand fallback's report, the shape fit, the
refit, the whole-body plan) stay dicts. :meth:`VideoReport.to_dict` is the JSON written.

:class:`DictReads` lets a report (and a section, and :class:`~dexavatar.video.inputs.VideoInput`)
be read like a dict: ``report["reprojection_px"]["all"]``, ``report.get("files")``; an item read
gives the JSON form (a section as its dict), the values ``report.json`` holds.
"""
from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Any

__all__ = ["DictReads", "VideoReport", "FitSchedule", "OutsideImage", "StepSeconds", "SecondsPerFrame",
           "PartErrors", "PartErrorsPerFrame", "FitQuality", "HandsFar"]

#: field metadata of an optional key: left out of the dict (and of item reads) while None
OMIT_NONE = {"omit_none": True}


def _as_dict(obj) -> dict:
    """``obj``'s fields in their order, nested sections (:class:`DictReads`) as dicts, optional
    keys left out while None; any other value (a Keypoints2D, an array) as it is."""
    out = {}
    for f in fields(obj):
        value = getattr(obj, f.name)
        if value is None and f.metadata.get("omit_none"):
            continue
        out[f.name] = _as_dict(value) if isinstance(value, DictReads) else value
    return out


class DictReads:
    """Read-only dict access to a dataclass: ``x[key]``, ``x.get(key)``, ``key in x``, ``x.keys()``;
    a nested section comes back as its dict. Keys are the ones :meth:`to_dict` writes."""

    def to_dict(self) -> dict:
        """The fields as a dict (nested sections as dicts, optional keys left out while None)."""
        return _as_dict(self)

    def keys(self) -> list[str]:
        return list(self.to_dict())

    def __getitem__(self, key: str) -> Any:
        names = {f.name: f for f in fields(self)}  # type: ignore[arg-type]
        if key not in names:
            raise KeyError(key)
        value = getattr(self, key)
        if value is None and names[key].metadata.get("omit_none"):
            raise KeyError(key)
        return _as_dict(value) if isinstance(value, DictReads) else value

    def get(self, key: str, default: Any = None) -> Any:
        try:
            return self[key]
        except KeyError:
            return default

    def __contains__(self, key: object) -> bool:
        return isinstance(key, str) and self.get(key, _MISSING) is not _MISSING


_MISSING = object()


@dataclass
class FitSchedule(DictReads):
    """How the fit ran: ``schedule`` (``"frame"``, ``"sequence"`` or ``"independent"`` for a
    preset without the temporal term), ``window`` (frames a window, 0 the whole clip; None unless
    ``sequence``), ``iterations`` (LBFGS iterations a stage)."""

    schedule: str
    window: int | None
    iterations: int


@dataclass
class OutsideImage(DictReads):
    """Points the detector placed beyond ``margin`` (share of the image size) outside the image:
    their count, the frames with any, and the factor their confidence was scaled by."""

    points: int
    frames: int
    conf_scale: float
    margin: float


@dataclass
class StepSeconds(DictReads):
    """Wall seconds of each step; ``outputs`` only when ``out`` was given, ``total`` set at the end."""

    read: float
    detect: float
    init: float
    fit: float
    outputs: float | None = field(default=None, metadata=OMIT_NONE)
    total: float | None = field(default=None, metadata=OMIT_NONE)


@dataclass
class SecondsPerFrame(DictReads):
    """Seconds a frame of the detection, the initialisation and the fit."""

    detection: float
    init: float
    fit: float


@dataclass
class PartErrors(DictReads):
    """One number for all points, the body's and the hands' (None where no point counted)."""

    all: float | None
    body: float | None
    hands: float | None


@dataclass
class PartErrorsPerFrame(DictReads):
    """Per frame (T,) lists for all points, the body's and the hands' (None where no point counted)."""

    all: list[float | None]
    body: list[float | None]
    hands: list[float | None]


@dataclass
class FitQuality(DictReads):
    """Whether the fit is a bad one: the mean errors as a share of the image height, the
    ``threshold`` share, ``bad_fit``, the frames over it and the warning printed (or None)."""

    reprojection_share_of_height: PartErrors
    threshold: float
    bad_fit: bool
    bad_frames: list[int]
    warning: str | None


@dataclass
class HandsFar(DictReads):
    """Frames whose fitted hand is far from a confident detection: the threshold (px and share of
    the image height), the frames, and per hand the per-frame mean distance (px, None where the
    hand had no confident detection)."""

    threshold_px: float
    share_of_height: float
    frames: list[int]
    per_frame_px: dict[str, list[float | None]]


@dataclass
class VideoReport(DictReads):
    """What ``report.json`` holds (:func:`~dexavatar.video.fit_video.fit_video`).

    ``source``, ``input`` (the kind: video, frames, image, keypoints, ...), ``method`` (the preset's
    name), ``frames``, ``fps``, ``schedule``, ``image_size`` ``[W, H]``, ``one_handed`` (as asked),
    ``threads`` (torch's), ``outside_image``, ``seconds`` and ``seconds_per_frame``;
    ``reprojection_px`` (clip means) and ``per_frame_reprojection_px`` over the points with
    confidence > ``reprojection_min_conf``; ``frames_without_person``; ``flagged_frames`` (frame ->
    flags) and ``flag_counts`` (flag -> frames); ``decision`` (the Hand Decision Maker's verdict);
    ``orientation`` (how the fitted body leans, :func:`~dexavatar.video.upright.tilt_summary`:
    per frame ``tilt_deg`` etc., their medians and maxima, ``hips_used``, ``held``, ``hip_conf``,
    the prior's ``sigma_deg``); ``input_orientation`` (EXIF or rotation tag; None for keypoints);
    ``hands`` (the hand fallback's report, :func:`~dexavatar.video.hands.recover_hands`; None where
    it did not run); ``shape`` (the clip shape fit, or ``{"enabled": False}``); ``fit_quality``;
    ``refit`` (:func:`~dexavatar.video.refit.refit_lost_frames`); ``hands_far``; ``body_parts``
    (``["upper"]`` or ``["upper", "legs"]``) with ``body_parts_reason``; ``whole_body`` (the plan's
    details, the body prior used and the camera depths); with ``out`` given, ``files`` (the names
    written) and ``file_hashes`` (path -> SHA-256 of every file but report.json and run.json).
    """

    source: str
    input: str
    method: str
    frames: int
    fps: float
    schedule: FitSchedule
    image_size: list[int]
    one_handed: bool | None
    threads: int
    outside_image: OutsideImage
    seconds: StepSeconds
    seconds_per_frame: SecondsPerFrame
    reprojection_px: PartErrors
    reprojection_min_conf: float
    per_frame_reprojection_px: PartErrorsPerFrame
    frames_without_person: list[int]
    flagged_frames: dict[int, list[str]]
    flag_counts: dict[str, int]
    decision: dict
    orientation: dict
    input_orientation: dict | None
    hands: dict | None
    shape: dict
    fit_quality: FitQuality
    refit: dict
    hands_far: HandsFar
    body_parts: list[str]
    body_parts_reason: str
    whole_body: dict
    files: list[str] | None = field(default=None, metadata=OMIT_NONE)
    file_hashes: dict[str, str] | None = field(default=None, metadata=OMIT_NONE)

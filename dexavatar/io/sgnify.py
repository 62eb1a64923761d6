"""The SGNify evaluation set on disk (docs/conventions.md, "Evaluation protocol"): signs, central frames, ground-truth meshes.

Files (from the released DexAvatar code, ``data/signs.txt`` and ``data/segment.json``):

- ``signs.txt``: one sign a line, ``<Name> <class>``; class ``0`` = one-handed, ``~0`` =
  two-handed (the real file: 57 signs, 15 ``0`` and 42 ``~0``, CRLF line ends). Blank lines and
  ``#`` comments are skipped.
- ``segment.json``: ``{sign: [start, end]}``, the central frames ``range(start, end)`` (end
  exclusive, so a sign contributes ``end - start`` frames; the real file sums to 2,872, the
  paper's frame count).

Per-sign folders, the default layout (:data:`DEFAULT_LAYOUT`, all configurable)::

    <root>/signs.txt
    <root>/segment.json
    <root>/<sign>/images/<frame:06d>.png      frames (any of IMAGE_EXTS)
    <root>/<sign>/gt_meshes/<frame:06d>.obj   ground-truth SMPL-X meshes

If ``<sign>/gt_meshes/<frame:06d>.obj`` is absent, the mesh can instead come from the sorted
``*.obj`` files of the first existing fallback folder (``gt``, ``meshes``), indexed by the frame
number (file ``i`` of the sorted list = frame ``i``), as some releases number meshes per clip.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "read_signs",
    "read_segments",
    "total_central_frames",
    "SgnifyLayout",
    "DEFAULT_LAYOUT",
    "SgnifyEvalSet",
    "SgnifyFormatError",
    "IMAGE_EXTS",
]

IMAGE_EXTS = (".png", ".jpg", ".jpeg")


class SgnifyFormatError(ValueError):
    """A malformed SGNify file; the message names the file and the line / key."""


def read_signs(path) -> list[tuple[str, bool]]:
    """``signs.txt`` -> ``[(name, one_handed), ...]`` in file order (``0`` one-handed, ``~0`` two)."""
    path = Path(path)
    if not path.is_file():
        raise SgnifyFormatError(f"{path}: no such file")
    out, seen = [], set()
    for n, raw in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        parts = line.split()
        if len(parts) != 2 or parts[1] not in ("0", "~0"):
            raise SgnifyFormatError(f"{path}, line {n}: expected '<Name> 0' or '<Name> ~0', got {line!r}")
        if parts[0] in seen:
            raise SgnifyFormatError(f"{path}, line {n}: sign {parts[0]!r} listed twice")
        seen.add(parts[0])
        out.append((parts[0], parts[1] == "0"))
    return out


def read_segments(path) -> dict[str, tuple[int, int]]:
    """``segment.json`` -> ``{sign: (start, end)}``; central frames are ``range(start, end)``."""
    path = Path(path)
    if not path.is_file():
        raise SgnifyFormatError(f"{path}: no such file")
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as e:
        raise SgnifyFormatError(f"{path}: not valid JSON ({e})") from None
    if not isinstance(data, dict):
        raise SgnifyFormatError(f"{path}: expected {{sign: [start, end]}}, got {type(data).__name__}")
    out = {}
    for name, se in data.items():
        ok = (
            isinstance(se, (list, tuple))
            and len(se) == 2
            and all(isinstance(v, int) and not isinstance(v, bool) for v in se)
        )
        if not ok:
            raise SgnifyFormatError(f"{path}: sign {name!r}: expected [start, end] integers, got {se!r}")
        start, end = se
        if start < 0 or end <= start:
            raise SgnifyFormatError(f"{path}: sign {name!r}: need 0 <= start < end, got [{start}, {end}]")
        out[name] = (start, end)
    return out


def total_central_frames(segments: dict) -> int:
    """Σ (end - start) over the signs (2,872 for the real ``segment.json``)."""
    return int(sum(e - s for s, e in segments.values()))


@dataclass(frozen=True)
class SgnifyLayout:
    """Where things are under ``root``; ``{sign}`` and ``{frame}`` are filled in."""

    signs_file: str = "signs.txt"
    segments_file: str = "segment.json"
    images: str = "{sign}/images/{frame:06d}"  # + one of IMAGE_EXTS
    mesh: str = "{sign}/gt_meshes/{frame:06d}.obj"
    mesh_fallback_dirs: tuple[str, ...] = ("gt", "meshes")  # under <root>/<sign>/


DEFAULT_LAYOUT = SgnifyLayout()


@dataclass
class SgnifyEvalSet:
    """The evaluation folder. ``signs``: [(name, one_handed)], ``segments``: {name: (start, end)}.

    >>> ev = SgnifyEvalSet("/data/sgnify")          # doctest: +SKIP
    >>> for sign, one_handed in ev.signs:            # doctest: +SKIP
    ...     for f in ev.central_frames(sign):
    ...         verts, faces = ev.gt_mesh(sign, f)
    """

    root: Path
    layout: SgnifyLayout = DEFAULT_LAYOUT
    signs: list = field(init=False)
    segments: dict = field(init=False)

    def __post_init__(self):
        self.root = Path(self.root)
        if not self.root.is_dir():
            raise SgnifyFormatError(f"{self.root}: not a folder")
        self.signs = read_signs(self.root / self.layout.signs_file)
        self.segments = read_segments(self.root / self.layout.segments_file)
        self._fallback_cache = {}

    # ---------------------------------------------------------------- queries
    @property
    def sign_names(self) -> list[str]:
        return [s for s, _ in self.signs]

    def one_handed(self, sign: str) -> bool:
        for s, one in self.signs:
            if s == sign:
                return one
        raise KeyError(f"unknown sign {sign!r} (not in {self.layout.signs_file})")

    def central_frames(self, sign: str) -> range:
        if sign not in self.segments:
            raise KeyError(f"sign {sign!r} has no segment in {self.layout.segments_file}")
        start, end = self.segments[sign]
        return range(start, end)

    def total_frames(self) -> int:
        """Σ (end - start) over the listed signs that have a segment."""
        return int(sum(len(self.central_frames(s)) for s in self.sign_names if s in self.segments))

    def image_path(self, sign: str, frame: int) -> Path | None:
        stem = self.root / self.layout.images.format(sign=sign, frame=frame)
        for ext in IMAGE_EXTS:
            p = stem.with_name(stem.name + ext)
            if p.is_file():
                return p
        return None

    def mesh_path(self, sign: str, frame: int) -> Path | None:
        p = self.root / self.layout.mesh.format(sign=sign, frame=frame)
        if p.is_file():
            return p
        files = self._fallback_meshes(sign)
        if 0 <= frame < len(files):
            return files[frame]
        return None

    def _fallback_meshes(self, sign):
        if sign not in self._fallback_cache:
            files = []
            for d in self.layout.mesh_fallback_dirs:
                folder = self.root / sign / d
                if folder.is_dir():
                    files = sorted(folder.glob("*.obj"))
                    if files:
                        break
            self._fallback_cache[sign] = files
        return self._fallback_cache[sign]

    def gt_mesh(self, sign: str, frame: int, as_trimesh: bool = False):
        """Ground-truth mesh -> (vertices (V, 3) float32, faces (F, 3) int64), or a trimesh."""
        import trimesh

        p = self.mesh_path(sign, frame)
        if p is None:
            raise FileNotFoundError(
                f"no ground-truth mesh for sign {sign!r} frame {frame} under {self.root} "
                f"(looked for {self.layout.mesh.format(sign=sign, frame=frame)} and "
                f"{'/'.join(self.layout.mesh_fallback_dirs)}/*.obj)"
            )
        mesh: Any = trimesh.load(p, process=False, force="mesh")  # a Trimesh (force="mesh")
        if as_trimesh:
            return mesh
        return np.asarray(mesh.vertices, dtype=np.float32), np.asarray(mesh.faces, dtype=np.int64)

    # ---------------------------------------------------------------- checks
    def validate(self, check_images: bool = True, check_meshes: bool = True) -> dict:
        """What is missing, by name. Returns a dict (all lists empty = complete):

        - ``no_segment``: signs in signs.txt without a segment;
        - ``no_sign``: segments for signs not in signs.txt;
        - ``no_folder``: listed signs without ``<root>/<sign>/``;
        - ``missing_images`` / ``missing_meshes``: ``{sign: [frame, ...]}`` central frames
          without an image / a ground-truth mesh (signs with no folder are not repeated here).
        """
        names = self.sign_names
        report: dict[str, Any] = {
            "no_segment": [s for s in names if s not in self.segments],
            "no_sign": [s for s in self.segments if s not in names],
            "no_folder": [s for s in names if not (self.root / s).is_dir()],
            "missing_images": {},
            "missing_meshes": {},
        }
        for s in names:
            if s not in self.segments or s in report["no_folder"]:
                continue
            frames = self.central_frames(s)
            if check_images:
                miss = [f for f in frames if self.image_path(s, f) is None]
                if miss:
                    report["missing_images"][s] = miss
            if check_meshes:
                miss = [f for f in frames if self.mesh_path(s, f) is None]
                if miss:
                    report["missing_meshes"][s] = miss
        return report

    @staticmethod
    def is_complete(report: dict) -> bool:
        return not any(report.values())

    @staticmethod
    def format_report(report: dict) -> str:
        """Human-readable lines, one per problem kind (empty string when complete)."""
        lines = []
        for key in ("no_segment", "no_sign", "no_folder"):
            if report.get(key):
                lines.append(f"{key}: {', '.join(report[key])}")
        for key in ("missing_images", "missing_meshes"):
            for s, frames in report.get(key, {}).items():
                shown = ", ".join(str(f) for f in frames[:10]) + (" ..." if len(frames) > 10 else "")
                lines.append(f"{key}: {s}: {len(frames)} frames ({shown})")
        return "\n".join(lines)

"""The in-memory pose sequence, :class:`MotionSequence` (SMPL-X parameters per frame; field
shapes in the :mod:`dexavatar.io.motion` docstring), the per-frame field tables it checks
against, and :data:`Z_UP_TO_Y_UP`."""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import roma
import torch

__all__ = ["MotionSequence", "Z_UP_TO_Y_UP"]

#: World rotation from a z-up frame (AMASS) to the kit's y-up frame: (x, y, z) -> (x, z, -y).
Z_UP_TO_Y_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])

_LAYOUTS = ("smplh", "smplx")

# field -> trailing shape per frame (None: any width)
_FRAME_FIELDS: dict[str, tuple] = {
    "global_orient": (3,),
    "body_pose": (21, 3),
    "left_hand_pose": (15, 3),
    "right_hand_pose": (15, 3),
    "jaw_pose": (3,),
    "transl": (3,),
}
_OPTIONAL_FRAME_FIELDS: dict[str, tuple] = {
    "expression": (None,),
    "leye_pose": (3,),
    "reye_pose": (3,),
}


# --- the in-memory sequence ---------------------------------------------------------------


@dataclass(eq=False, repr=False)
class MotionSequence:
    """A pose sequence of T frames as SMPL-X parameters (numpy float32; shapes in the
    :mod:`dexavatar.io.motion` docstring).

    ``fps`` frames per second; ``gender`` of the body model the file was made for (or None);
    ``source`` the file it came from; ``layout`` what the file held (``"smplh"`` or
    ``"smplx"``); ``meta`` everything else in the file (not sliced or concatenated);
    ``frame_data`` extra per-frame arrays (leading dim T, e.g. labels), which travel with
    :meth:`slice`, :meth:`concat` and the kit's writers.

    ``(T, 63)`` body and ``(T, 45)`` hand arrays are reshaped on construction. Construction
    does not check values; loaders call :meth:`validate`, and so should generators.
    """

    global_orient: np.ndarray
    body_pose: np.ndarray
    left_hand_pose: np.ndarray
    right_hand_pose: np.ndarray
    jaw_pose: np.ndarray
    transl: np.ndarray
    betas: np.ndarray
    fps: float
    expression: np.ndarray | None = None
    gender: str | None = None
    source: str = "<memory>"
    layout: str = "smplx"
    meta: dict = field(default_factory=dict)
    frame_data: dict = field(default_factory=dict)
    leye_pose: np.ndarray | None = None
    reye_pose: np.ndarray | None = None

    def __post_init__(self):
        for name in (*_FRAME_FIELDS, *_OPTIONAL_FRAME_FIELDS, "betas"):
            value = getattr(self, name)
            if value is None:
                continue
            arr = np.asarray(_to_numpy(value), dtype=np.float32)
            if name in ("body_pose", "left_hand_pose", "right_hand_pose"):
                count = _FRAME_FIELDS[name][0]
                if arr.ndim == 2 and arr.shape[1] == count * 3:
                    arr = arr.reshape(arr.shape[0], count, 3)
            setattr(self, name, arr)
        self.fps = float(self.fps)
        self.source = str(self.source)
        self.frame_data = {k: np.asarray(_to_numpy(v)) for k, v in self.frame_data.items()}

    # -- basic protocol --

    def __len__(self) -> int:
        return int(self.global_orient.shape[0])

    @property
    def num_frames(self) -> int:
        return len(self)

    @property
    def duration(self) -> float:
        """Length in seconds (T / fps)."""
        return len(self) / self.fps

    @property
    def per_frame_betas(self) -> bool:
        return self.betas.ndim == 2

    def __repr__(self) -> str:
        extra = f", expression={self.expression.shape[1]}" if self.expression is not None else ""
        return (
            f"MotionSequence(T={len(self)}, fps={self.fps:g}, layout={self.layout!r}, "
            f"gender={self.gender!r}, betas={tuple(self.betas.shape)}{extra}, source={self.source!r})"
        )

    # -- checks --

    def validate(self) -> MotionSequence:
        """Check shapes, frame counts and values; raise ValueError naming the source and field.

        Returns ``self`` so loaders can ``return seq.validate()``.
        """
        where = self.source
        T = None
        for name, trailing in {**_FRAME_FIELDS, **_OPTIONAL_FRAME_FIELDS}.items():
            value = getattr(self, name)
            if value is not None:
                value = np.asarray(_to_numpy(value))
            if value is None:
                if name in _FRAME_FIELDS:
                    raise ValueError(
                        f"{where}: field {name!r} is missing; expected an array of shape (T, {_fmt(trailing)})."
                    )
                continue
            ok = value.ndim == 1 + len(trailing) and all(
                want is None or got == want for got, want in zip(value.shape[1:], trailing)
            )
            if not ok:
                raise ValueError(
                    f"{where}: field {name!r} has shape {tuple(value.shape)}; expected (T, {_fmt(trailing)})."
                )
            if T is None:
                T = value.shape[0]
            elif value.shape[0] != T:
                raise ValueError(
                    f"{where}: field {name!r} has {value.shape[0]} frames but "
                    f"'global_orient' has {T}; every per-frame field needs the same T."
                )
            _check_finite(value, where, f"field {name!r}")
        if T == 0:
            raise ValueError(f"{where}: the sequence has no frames (T = 0).")
        b = np.asarray(_to_numpy(self.betas))
        if not (b.ndim == 1 or (b.ndim == 2 and b.shape[0] == T)):
            raise ValueError(f"{where}: field 'betas' has shape {tuple(b.shape)}; expected (Nb,) or (T={T}, Nb).")
        _check_finite(b, where, "field 'betas'")
        if not (math.isfinite(self.fps) and self.fps > 0):
            raise ValueError(f"{where}: field 'fps' is {self.fps}; expected a positive frame rate.")
        if self.layout not in _LAYOUTS:
            raise ValueError(f"{where}: field 'layout' is {self.layout!r}; expected one of {_LAYOUTS}.")
        if self.gender is not None and not isinstance(self.gender, str):
            raise ValueError(f"{where}: field 'gender' is {self.gender!r}; expected a string or None.")
        for key, value in self.frame_data.items():
            if value.ndim == 0 or value.shape[0] != T:
                raise ValueError(
                    f"{where}: frame_data[{key!r}] has shape {tuple(value.shape)}; "
                    f"expected a leading dimension of T = {T}."
                )
        return self

    # -- views --

    def slice(self, start: int | None = None, stop: int | None = None, step: int = 1) -> MotionSequence:
        """Frames ``start:stop:step`` (Python slice semantics) as a new sequence; fps / step."""
        if step is None:
            step = 1
        if step < 1:
            raise ValueError(f"{self.source}: slice step must be a positive integer, got {step}.")
        sl = slice(start, stop, step)
        kw: dict[str, Any] = {
            name: (None if getattr(self, name) is None else getattr(self, name)[sl].copy())
            for name in (*_FRAME_FIELDS, *_OPTIONAL_FRAME_FIELDS)
        }
        betas = self.betas[sl].copy() if self.per_frame_betas else self.betas.copy()
        return MotionSequence(
            **kw,
            betas=betas,
            fps=self.fps / step,
            gender=self.gender,
            source=self.source,
            layout=self.layout,
            meta=dict(self.meta),
            frame_data={k: v[sl].copy() for k, v in self.frame_data.items()},
        )

    def take(self, index) -> MotionSequence:
        """The frames picked by ``index`` (a boolean mask (T,) or integer indices) as a new
        sequence. The fps is kept; ``meta["frames_taken"]`` records that the frames may no
        longer be evenly spaced (filtered corpora)."""
        index = np.asarray(index)
        if index.dtype == bool and index.shape != (len(self),):
            raise ValueError(f"{self.source}: a frame mask must have shape ({len(self)},), got {index.shape}.")
        kw: dict[str, Any] = {
            name: (None if getattr(self, name) is None else getattr(self, name)[index].copy())
            for name in (*_FRAME_FIELDS, *_OPTIONAL_FRAME_FIELDS)
        }
        betas = self.betas[index].copy() if self.per_frame_betas else self.betas.copy()
        return MotionSequence(
            **kw,
            betas=betas,
            fps=self.fps,
            gender=self.gender,
            source=self.source,
            layout=self.layout,
            meta=dict(self.meta, frames_taken=True),
            frame_data={k: v[index].copy() for k, v in self.frame_data.items()},
        )

    @classmethod
    def concat(cls, sequences: Iterable[MotionSequence]) -> MotionSequence:
        """Frames of several sequences one after another.

        All must have the same fps and the same ``frame_data`` keys. Betas stay per-sequence
        when all are equal, else become per-frame (T, Nb), zero-padded to the widest. A field
        that only some have (expression, eyes) is zero-filled for the others. Gender and
        layout are kept when all agree (else None / ``"smplx"``); ``meta`` is the first's,
        with ``meta["sources"]`` listing every source.
        """
        seqs = list(sequences)
        if not seqs:
            raise ValueError("MotionSequence.concat needs at least one sequence.")
        first = seqs[0]
        for s in seqs[1:]:
            if not math.isclose(s.fps, first.fps, rel_tol=1e-6):
                raise ValueError(
                    f"cannot concatenate {s.source} at {s.fps:g} fps with {first.source} "
                    f"at {first.fps:g} fps; resample first."
                )
            if set(s.frame_data) != set(first.frame_data):
                raise ValueError(
                    f"cannot concatenate {s.source} (frame_data keys {sorted(s.frame_data)}) with "
                    f"{first.source} (frame_data keys {sorted(first.frame_data)})."
                )
        kw: dict[str, Any] = {name: np.concatenate([getattr(s, name) for s in seqs]) for name in _FRAME_FIELDS}
        for name in _OPTIONAL_FRAME_FIELDS:
            present = [getattr(s, name) for s in seqs if getattr(s, name) is not None]
            if not present:
                kw[name] = None
                continue
            width = max(p.shape[1] for p in present)
            kw[name] = np.concatenate([_pad_cols(getattr(s, name), len(s), width) for s in seqs])
        if all(not s.per_frame_betas for s in seqs) and all(
            s.betas.shape == first.betas.shape and np.array_equal(s.betas, first.betas) for s in seqs
        ):
            betas = first.betas.copy()
        else:
            width = max(s.betas.shape[-1] for s in seqs)
            betas = np.concatenate(
                [_pad_cols(np.broadcast_to(s.betas, (len(s), s.betas.shape[-1])), len(s), width) for s in seqs]
            )
        genders = {s.gender for s in seqs}
        layouts = {s.layout for s in seqs}
        meta = dict(first.meta)
        meta["sources"] = [s.source for s in seqs]
        return cls(
            **kw,
            betas=betas,
            fps=first.fps,
            gender=genders.pop() if len(genders) == 1 else None,
            source=seqs[0].source if len(seqs) == 1 else "concat(" + ", ".join(s.source for s in seqs) + ")",
            layout=layouts.pop() if len(layouts) == 1 else "smplx",
            meta=meta,
            frame_data={k: np.concatenate([s.frame_data[k] for s in seqs]) for k in first.frame_data},
        )

    def rotate_world(self, R, root_rest) -> MotionSequence:
        """The same motion seen in a world rotated by ``R`` (3, 3): every vertex v becomes R v.

        ``root_rest`` (3,) or (T, 3) is the rest-pose pelvis joint of this body (the body
        model's ``joints[..., 0, :]`` at zero pose and zero ``transl`` for these betas), which
        the root rotation pivots on: ``global_orient <- R·G`` and
        ``transl <- R (J0 + t) - J0``. E.g. ``seq.rotate_world(Z_UP_TO_Y_UP, j0)`` turns an
        AMASS (z-up) sequence into the kit's y-up frame.
        """
        R = torch.as_tensor(np.asarray(R, np.float64))
        if R.shape != (3, 3):
            raise ValueError(f"{self.source}: rotate_world needs a (3, 3) rotation, got shape {tuple(R.shape)}.")
        j0 = np.broadcast_to(np.asarray(_to_numpy(root_rest), np.float64), (len(self), 3))
        G = roma.rotvec_to_rotmat(torch.as_tensor(self.global_orient, dtype=torch.float64))
        out = self.slice()
        out.global_orient = roma.rotmat_to_rotvec(R @ G).numpy().astype(np.float32)
        out.transl = ((j0 + self.transl) @ R.numpy().T - j0).astype(np.float32)
        if np.allclose(R.numpy(), Z_UP_TO_Y_UP) and self.meta.get("up_axis") == "z":
            out.meta["up_axis"] = "y"
        else:
            out.meta.pop("up_axis", None)
        return out

    # -- to / from the body model --

    def to_params(
        self,
        device: str | torch.device | None = None,
        dtype: torch.dtype = torch.float32,
        num_betas: int | None = None,
        num_expression: int | None = None,
    ) -> dict[str, torch.Tensor]:
        """Keyword arguments for :class:`dexavatar.body_model.BodyModel` (``model(**params)``).

        Every tensor has leading dim T; betas are broadcast to (T, Nb). ``num_betas`` /
        ``num_expression`` keep only the first coefficients (e.g. 10 of AMASS's 16 betas, for a
        10-beta model). Eye poses and expression are included only when the sequence has them.
        """
        T = len(self)

        def t(a):
            return torch.as_tensor(np.array(a), dtype=dtype, device=device)  # a copy: never aliases the sequence

        betas = np.broadcast_to(self.betas, (T, self.betas.shape[-1]))
        if num_betas is not None:
            betas = betas[:, :num_betas]
        params = {name: t(getattr(self, name)) for name in _FRAME_FIELDS}
        params["betas"] = t(betas)
        if self.expression is not None:
            expr = self.expression if num_expression is None else self.expression[:, :num_expression]
            params["expression"] = t(expr)
        for name in ("leye_pose", "reye_pose"):
            if getattr(self, name) is not None:
                params[name] = t(getattr(self, name))
        return params

    @classmethod
    def from_params(cls, params: Mapping[str, Any], fps: float, **kw) -> MotionSequence:
        """A sequence from body-model keyword arguments (tensors or arrays, leading dim T).

        Missing poses and ``transl`` are zeros, missing betas zeros(10); other keyword
        arguments (``gender``, ``source``, ``layout``, ``meta``, ``frame_data``) pass through.
        """
        arrays = {k: np.asarray(_to_numpy(v), dtype=np.float32) for k, v in params.items() if v is not None}
        unknown = set(arrays) - set(_FRAME_FIELDS) - set(_OPTIONAL_FRAME_FIELDS) - {"betas"}
        if unknown:
            raise ValueError(
                f"from_params: unknown parameter(s) {sorted(unknown)}; expected body-model "
                f"keywords {sorted([*_FRAME_FIELDS, *_OPTIONAL_FRAME_FIELDS, 'betas'])}."
            )
        T = _frames_of(arrays, "from_params")
        full: dict[str, Any] = {
            name: arrays.get(name, np.zeros((T, *trailing), np.float32)) for name, trailing in _FRAME_FIELDS.items()
        }
        betas = arrays.get("betas", np.zeros(10, np.float32))
        return cls(
            **full,
            betas=betas,
            fps=fps,
            expression=arrays.get("expression"),
            leye_pose=arrays.get("leye_pose"),
            reye_pose=arrays.get("reye_pose"),
            **kw,
        )


# --- helpers -------------------------------------------------------------------------------


def _to_numpy(value):
    if isinstance(value, torch.Tensor):
        return value.detach().cpu().numpy()
    return value


def _fmt(trailing: tuple) -> str:
    return ", ".join("Ne" if t is None else str(t) for t in trailing)


def _pad_cols(a: np.ndarray | None, T: int, width: int) -> np.ndarray:
    out = np.zeros((T, width), np.float32)
    if a is not None:
        out[:, : a.shape[1]] = a
    return out


def _check_finite(a: np.ndarray, where: str, what: str, columns: bool = False) -> None:
    bad = ~np.isfinite(a)
    if bad.any():
        idx = np.argwhere(bad)[0]
        loc = f"frame {idx[0]}" + (f", column {idx[1]}" if columns and len(idx) > 1 else "")
        raise ValueError(
            f"{where}: {what} has {int(bad.sum())} NaN/inf value(s) (first at {loc}); expected finite numbers."
        )


def _frames_of(arrays: Mapping[str, np.ndarray], where) -> int:
    counts = {k: v.shape[0] for k, v in arrays.items() if v is not None and v.ndim >= 1 and k != "betas"}
    if not counts:
        raise ValueError(f"{where}: no per-frame arrays to take the frame count from.")
    T = max(counts.values())
    if len(set(counts.values())) > 1:
        listing = ", ".join(f"{k!r}: {n}" for k, n in counts.items())
        raise ValueError(f"{where}: inconsistent frame counts ({listing}); expected the same T everywhere.")
    if T == 0:
        raise ValueError(f"{where}: the sequence has no frames (T = 0).")
    return T

"""The manual-alphabet handshapes of the synthetic signing world (docs/conventions.md).

Handshapes are per-joint (twist, splay, bend) profiles in degrees, in the anatomical convention
of :mod:`dexavatar.anatomy` (bend > 0 = flexion towards the palm, splay > 0 = towards the little
finger, twist about the bone; the same numbers mean the same motion on either hand), converted
to axis-angle with :func:`dexavatar.anatomy.hand_angles_to_pose`. Used by the fingerspelling
corpus (:mod:`~dexavatar.synthetic.hand_corpus`), the signing corpus
(:mod:`~dexavatar.synthetic.body_corpus`) and the evaluation set.

>>> handshape_angles("A").shape                     # (15, 3) degrees, SMPL-X hand joint order
(15, 3)
"""
from __future__ import annotations

import numpy as np

__all__ = ["HANDSHAPES", "ONE_HANDED_LETTERS", "TWO_HANDED_LETTERS", "SPELL_WRIST", "LETTER_WRIST",
           "handshape_angles"]

# ------------------------------------------------------------------------------------------
# finger and thumb profiles
# finger: (MCP splay, MCP bend, PIP bend, DIP bend); thumb: (CMC twist, CMC splay, CMC bend,
# MCP splay, MCP bend, IP bend). Degrees, anatomical convention (module doc).
# ------------------------------------------------------------------------------------------
STRAIGHT = (0, 0, 0, 0)
FIST = (0, 85, 95, 60)        # curled into the palm
CURL_O = (0, 50, 55, 35)      # rounded, tips meet the thumb (O)
CURL_C = (0, 30, 35, 25)      # open curve (C)
HOOK = (0, 15, 95, 70)        # straight MCP, hooked PIP / DIP (X)
FOLD = (0, 75, 60, 30)        # folded over the thumb (M, N)
E_CURL = (0, 60, 100, 75)     # tips pulled down to the palm (E)
RELAX = (0, 15, 20, 10)       # resting hand

T_OUT = (0, -12, 5, 0, 5, 0)          # abducted in the palm plane (L, Y, 5)
T_SIDE = (-34, 26, 0, 0, 39, 60)      # alongside the index (A)
T_OVER = (-42, 32, 31, 0, 51, 45)     # across the front of the curled fingers (S)
T_ACROSS = (-42, -29, 37, 0, 87, 64)  # folded across the palm (B)
T_TUCK_T = (-42, 42, 11, 0, 43, 46)   # between index and middle (T)
T_TUCK_N = (-42, 42, 7, 0, 47, 79)    # under index and middle (N)
T_TUCK_M = (-42, -42, 64, 0, 62, 53)  # under index, middle and ring (M)
T_O = (-32, 21, 36, 0, 37, 21)        # tip on the index tip (O, F)
T_C = (-5, 32, 29, 0, 11, 5)          # opposed, curved (C)
T_D = (-42, 7, 58, 0, 32, 13)         # tip on the middle-finger tip (D)
T_E = (-42, 42, 0, 0, 70, 83)         # under the curled fingertips (E)
T_K = (-42, 42, 44, 0, 16, 6)         # tip at the middle finger's base (K, P)
T_W = (-42, -30, 61, 0, 66, 36)       # holds the pinky down (W)
T_HOLD = (-42, -35, 56, 0, 57, 36)    # holds ring and pinky down (H, U, V, R)
T_G = (-10, 42, 9, 0, 14, 8)          # parallel to the index (G, Q)
T_REL = (0, 5, 10, 0, 10, 5)          # relaxed


def _shape(index=STRAIGHT, middle=STRAIGHT, ring=STRAIGHT, pinky=STRAIGHT, thumb=T_REL) -> np.ndarray:
    """(15, 3) (twist, splay, bend) degrees in SMPL-X hand order from per-finger profiles."""
    a = np.zeros((15, 3))
    for f, spec in enumerate((index, middle, pinky, ring)):  # SMPL-X order: index, middle, pinky, ring
        sp, b1, b2, b3 = spec
        a[3 * f, 1] = sp
        a[3 * f:3 * f + 3, 2] = (b1, b2, b3)
    tw, sp1, b1, sp2, b2, b3 = thumb
    a[12] = (tw, sp1, b1)
    a[13] = (0, sp2, b2)
    a[14] = (0, 0, b3)
    return a


def _spl(spec, splay):
    return (splay,) + tuple(spec[1:])


# One row per letter: (angles (15, 3), comment). Wrist orientations of the body pose are in
# LETTER_WRIST below.
HANDSHAPES: dict[str, tuple[np.ndarray, str]] = {
    "A": (_shape(FIST, FIST, FIST, FIST, T_SIDE), "fist, thumb alongside the index"),
    "B": (_shape(_spl(STRAIGHT, 3), STRAIGHT, _spl(STRAIGHT, -2), _spl(STRAIGHT, -3), T_ACROSS),
          "flat fingers together, thumb across the palm"),
    "C": (_shape(CURL_C, CURL_C, CURL_C, CURL_C, T_C), "all fingers curved, thumb opposed: a C"),
    "D": (_shape(STRAIGHT, CURL_O, CURL_O, CURL_O, T_D), "index up, the others curved onto the thumb tip"),
    "E": (_shape(E_CURL, E_CURL, E_CURL, E_CURL, T_E), "fingertips pulled down to the tucked thumb"),
    "F": (_shape((0, 55, 60, 40), _spl(STRAIGHT, 5), _spl(STRAIGHT, 8), _spl(STRAIGHT, 15), T_O),
          "index and thumb tips touch in a ring, the other three straight and spread"),
    "G": (_shape((0, 10, 0, 0), FIST, FIST, FIST, T_G), "index straight, thumb parallel to it, others curled"),
    "H": (_shape((3, 8, 0, 0), (-3, 8, 0, 0), FIST, FIST, T_HOLD),
          "index and middle together pointing sideways (palm turned in), others held by the thumb"),
    "I": (_shape(FIST, FIST, FIST, _spl(STRAIGHT, 5), T_OVER), "little finger up, fist, thumb over the fingers"),
    "J": (_shape(FIST, FIST, FIST, _spl(STRAIGHT, 10), T_OVER), "as I (the J is traced by the wrist)"),
    "K": (_shape(_spl(STRAIGHT, -8), (6, 45, 0, 0), FIST, FIST, T_K),
          "index up, middle angled forward, thumb tip between them"),
    "L": (_shape(STRAIGHT, FIST, FIST, FIST, (0, -22, 5, 0, 5, 0)), "index up, thumb out: an L"),
    "M": (_shape(FOLD, FOLD, FOLD, FIST, T_TUCK_M), "three fingers folded over the tucked thumb"),
    "N": (_shape(FOLD, FOLD, FIST, FIST, T_TUCK_N), "two fingers folded over the tucked thumb"),
    "O": (_shape(CURL_O, CURL_O, CURL_O, CURL_O, T_O), "all fingertips round onto the thumb tip: an O"),
    "P": (_shape(_spl(STRAIGHT, -8), (6, 55, 0, 0), FIST, FIST, T_K), "K handshape pointing down"),
    "Q": (_shape((0, 20, 10, 0), FIST, FIST, FIST, T_G), "G handshape pointing down"),
    "R": (_shape(_spl(STRAIGHT, 5), _spl(STRAIGHT, -15), FIST, FIST, T_HOLD), "index and middle crossed"),
    "S": (_shape(FIST, FIST, FIST, FIST, T_OVER), "fist, thumb across the front of the fingers"),
    "T": (_shape((0, 70, 90, 50), FIST, FIST, FIST, T_TUCK_T), "fist, thumb tip between index and middle"),
    "U": (_shape(_spl(STRAIGHT, 3), _spl(STRAIGHT, -3), FIST, FIST, T_HOLD), "index and middle up together"),
    "V": (_shape(_spl(STRAIGHT, -12), _spl(STRAIGHT, 10), FIST, FIST, T_HOLD), "index and middle up, spread"),
    "W": (_shape(_spl(STRAIGHT, -12), STRAIGHT, _spl(STRAIGHT, 12), (0, 60, 70, 50), T_W),
          "index, middle, ring up and spread, thumb holds the little finger"),
    "X": (_shape(HOOK, FIST, FIST, FIST, T_OVER), "index hooked, fist"),
    "Y": (_shape(FIST, FIST, FIST, _spl(STRAIGHT, 20), (0, -25, 5, 0, 5, 0)), "thumb and little finger out"),
    "Z": (_shape(STRAIGHT, FIST, FIST, FIST, T_OVER), "index pointing (the Z is traced by the wrist)"),
    "5": (_shape(_spl(STRAIGHT, -12), _spl(STRAIGHT, 2), _spl(STRAIGHT, 10), _spl(STRAIGHT, 22), T_OUT),
          "open hand, fingers spread"),
    "point": (_shape(STRAIGHT, FIST, FIST, FIST, T_OVER), "index extended, the pointing hand of two-handed letters"),
    "relaxed": (_shape(RELAX, RELAX, _spl(RELAX, 3), _spl(RELAX, 6), T_REL), "resting hand, slightly curled"),
}
ONE_HANDED_LETTERS = tuple(chr(c) for c in range(ord("A"), ord("Z") + 1))

# Body pose while fingerspelling (right-arm convention, mirrored for the left arm): the forearm is
# pronated ~80 degrees and the wrist extended 20 so that the palm faces forward, fingers up; some
# letters change it: (wrist Euler offset (deg), pronation offset (deg)).
SPELL_WRIST = (0.0, 0.0, -20.0)
LETTER_WRIST = {"G": ((0, 0, 0), -70.0),   # palm turned in, index to the side
                "H": ((0, 0, 0), -70.0),
                "P": ((0, 0, 55), 0.0),    # wrist flexed: pointing down
                "Q": ((0, 0, 55), 0.0)}

# Two-handed letters (Auslan / BANZSL-like): dominant shape, non-dominant shape, contact offset of
# the dominant wrist from the non-dominant one (m; x towards the dominant side, y up, z forward).
TWO_HANDED_LETTERS: dict[str, tuple[str, str, tuple[float, float, float], str]] = {
    "A": ("point", "5", (0.06, 0.10, 0.05), "index touches the other thumb tip"),
    "E": ("point", "5", (0.04, 0.12, 0.04), "index touches the other index tip"),
    "I": ("point", "5", (0.02, 0.12, 0.03), "index touches the other middle tip"),
    "O": ("point", "5", (0.00, 0.11, 0.02), "index touches the other ring tip"),
    "U": ("point", "5", (-0.02, 0.10, 0.01), "index touches the other little-finger tip"),
    "B": ("S", "S", (0.05, 0.06, 0.02), "fist on fist"),
    "D": ("C", "point", (0.07, 0.04, 0.03), "curved hand against the other's index"),
    "F": ("U", "U", (0.05, 0.06, 0.03), "two fingers across two fingers"),
    "L": ("point", "B", (0.06, 0.05, 0.04), "index laid on the other palm"),
    "M": ("W", "B", (0.06, 0.05, 0.04), "three fingers on the other palm"),
    "N": ("U", "B", (0.06, 0.05, 0.04), "two fingers on the other palm"),
    "V": ("V", "B", (0.06, 0.05, 0.04), "spread two fingers on the other palm"),
}


def handshape_angles(name: str) -> np.ndarray:
    """(15, 3) (twist, splay, bend) degrees of a handshape of :data:`HANDSHAPES` (a copy)."""
    if name not in HANDSHAPES:
        raise ValueError(f"unknown handshape {name!r}; choose one of {sorted(HANDSHAPES)}")
    return HANDSHAPES[name][0].copy()

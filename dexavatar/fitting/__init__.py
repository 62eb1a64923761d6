"""Fitting (DESIGN §4.6): terms of the fitting objective. So far: L_pen on the CPU."""
from dexavatar.fitting.collision import (
    ADJACENT_PARTS, BODY_PARTS, PenetrationTerm, face_parts, find_collisions, part_pairs,
    penetration_loss,
)

__all__ = ["ADJACENT_PARTS", "BODY_PARTS", "PenetrationTerm", "face_parts", "find_collisions",
           "part_pairs", "penetration_loss"]

"""Share of real finger-mocap joint-frames the hand table flags, per hand convention.

Run: ``python tests/benchmarks/bm_real_hands.py AMASS_NPZ [--relaxed NPZ] [--table kit]``.
AMASS_NPZ is an AMASS SMPL-H / SMPL-X file (MANO-convention hands, flat hand = zero). The hands
are read in the open model's frames under each convention of
:func:`dexavatar.anatomy.hand_frames`; ``mano`` and ``mano_finger`` need MANO's relaxed mean hand,
taken from ``--relaxed`` (an SMPL-X / SMPL-H model ``.npz`` with ``hands_meanl`` / ``hands_meanr``,
or an AMASS file captured without finger markers, whose first frame's hands are that mean) and by
default from AMASS_NPZ's own first frame. Prints, per convention and hand, the share of
joint-frames flagged per joint and axis, the joint's mean angles, and the overall share.

A file whose hands are the same in every frame (a capture without finger markers) measures only
whether the relaxed hand itself passes; the script says so.
"""

from __future__ import annotations

import argparse

import numpy as np
import torch


def _relaxed(path: str):
    data = np.load(path, allow_pickle=False)
    if "hands_meanr" in data.files:
        return path
    from dexavatar.io.motion import load_amass_npz

    seq = load_amass_npz(path, fps=30.0)
    return {"left": seq.left_hand_pose[0].reshape(15, 3), "right": seq.right_hand_pose[0].reshape(15, 3)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("amass_npz")
    ap.add_argument("--relaxed", help="relaxed mean hand: model .npz or AMASS file (default: AMASS_NPZ's frame 0)")
    ap.add_argument("--table", default="kit", help="hand limit table (name or path)")
    ap.add_argument("--conventions", nargs="+", default=["model", "mano", "mano_finger"])
    args = ap.parse_args(argv)

    from dexavatar.anatomy import HAND_AXES, HAND_JOINTS, hand_frames, hand_pose_to_angles, load_hand_limits, violations
    from dexavatar.body_model import load_body_model
    from dexavatar.io.motion import load_amass_npz

    seq = load_amass_npz(args.amass_npz, fps=30.0)
    hands = {
        "left": torch.as_tensor(np.asarray(seq.left_hand_pose, np.float64).reshape(-1, 15, 3)),
        "right": torch.as_tensor(np.asarray(seq.right_hand_pose, np.float64).reshape(-1, 15, 3)),
    }
    model = load_body_model()
    limits = load_hand_limits(args.table)
    relaxed = _relaxed(args.relaxed or args.amass_npz)
    T = len(hands["left"])
    spread = {s: float((p - p[:1]).abs().max()) for s, p in hands.items()}
    print(f"{args.amass_npz}: {T} frames; largest change of a hand pose value from frame 0: "
          + ", ".join(f"{s} {v:.2e} rad" for s, v in spread.items()))
    if max(spread.values()) < 1e-6:
        print("  the hands are constant (no finger markers: MANO's relaxed hand in every frame): shares are 0 or 1 per "
              "joint, and a convention built from this file's relaxed hand reads the file against itself")
    print(f"table {limits.name}; relaxed hand from {args.relaxed or args.amass_npz + ' (frame 0)'}\n")

    summary = []
    for conv in args.conventions:
        frames = hand_frames(model, conv) if conv == "model" else hand_frames(model, conv, relaxed=relaxed)
        for side, pose in hands.items():
            angles = hand_pose_to_angles(pose, side, frames)
            flags = (violations(angles, limits) != 0).double()  # (T, 15, 3)
            any_axis = flags.amax(-1)  # (T, 15)
            share = float(any_axis.mean())
            summary.append((conv, side, share))
            print(f"{conv} / {side}: {100 * share:.1f} % of {T * 15} joint-frames flagged")
            print(f"  {'joint':8s} " + " ".join(f"{a:>6s}" for a in HAND_AXES) + "    any   mean " + "/".join(HAND_AXES))
            for j, name in enumerate(HAND_JOINTS):
                per_axis = " ".join(f"{100 * float(flags[:, j, k].mean()):5.1f}%" for k in range(3))
                mean = ", ".join(f"{float(v):6.1f}" for v in angles[:, j].mean(0))
                print(f"  {name:8s} {per_axis} {100 * float(any_axis[:, j].mean()):5.1f}%   ({mean})")
            print()
    print("overall (joint-frames flagged, left / right):")
    for conv in args.conventions:
        l, r = (s for c, _, s in summary if c == conv)
        print(f"  {conv:12s} {100 * l:5.1f} % / {100 * r:5.1f} %")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

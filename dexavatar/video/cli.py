"""``dexavatar fit-video VIDEO --out DIR``: fit the DexAvatar pipeline to your own clip on a CPU.

Added to the main command line by :func:`add_parser`; :func:`run` executes it (see
:func:`dexavatar.video.fit_video.fit_video` for the steps and the files written). Input
problems (missing or corrupt file, no person in any frame, mediapipe missing) raise
``ValueError`` / ``FileNotFoundError``, which the main CLI prints as one ``error:`` line
(exit code 2); nothing is written to ``--out`` then.
"""
from __future__ import annotations

import argparse
from pathlib import Path

# the command imports the video pipeline when it runs (as dexavatar.cli does: `--help` stays fast)

__all__ = ["add_parser", "run", "parse_image_size", "MAX_IMAGE_SIDE"]

#: the largest image side --image-size takes (16K video; a frame then is 0.75 GiB as RGB)
MAX_IMAGE_SIDE = 16384


def parse_image_size(text: str | None):
    """``"640x480"`` -> ``(640, 480)``; None stays None."""
    if text is None:
        return None
    parts = str(text).lower().replace(",", "x").split("x")
    try:
        w, h = (int(p) for p in parts)
    except ValueError:
        raise ValueError(f"--image-size expects WIDTHxHEIGHT in pixels, e.g. 640x480, got {text!r}") from None
    if w < 1 or h < 1:
        raise ValueError(f"--image-size expects positive sizes, got {text!r}")
    if max(w, h) > MAX_IMAGE_SIDE:
        raise ValueError(f"--image-size {text}: at most {MAX_IMAGE_SIDE} pixels a side (a {w}x{h} RGB frame alone "
                         f"is {3 * w * h / 2 ** 30:.1f} GiB); give the size of the images the keypoints come from")
    return w, h


def add_parser(sub) -> argparse.ArgumentParser:
    """Add the ``fit-video`` subcommand to the argparse subparsers object ``sub``."""
    p = sub.add_parser("fit-video", help="fit SMPL-X to your own video on a CPU (MediaPipe keypoints, DexAvatar fit)",
                       description="Read a video (or a folder of frames, a .pose file, a folder of keypoint JSON), "
                                   "detect 2D keypoints with MediaPipe Holistic, initialise without regressors, fit "
                                   "the DexAvatar method, and write parameters, meshes, a .glb, overlay videos and "
                                   "report.json into --out.")
    p.add_argument("video", metavar="VIDEO",
                   help="video file (.mp4, .mov, ...), one image (.jpg, .png: a one-frame fit, overlay.png), folder "
                        "of frames, .pose file, MMPose .json, a COCO-WholeBody annotation .json (one signer an "
                        "image), an OpenPose *_keypoints.json, or a folder of Sapiens / OpenPose keypoint JSON files")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder (written only when the fit succeeded)")
    p.add_argument("--overwrite", action="store_true",
                   help="replace an earlier fit-video output in --out whole (without it a used --out is refused; "
                        "a folder that is not a fit-video output never is)")
    p.add_argument("--method", default="dexavatar", help="preset in params/methods or a YAML path (default: dexavatar)")
    p.add_argument("--max-frames", type=int, metavar="N", help="fit at most N frames (after --stride)")
    p.add_argument("--stride", type=int, default=1, metavar="K", help="keep every K-th frame (default 1)")
    p.add_argument("--one-handed", action="store_true",
                   help="a one-handed sign: the Hand Decision Maker picks the dominant hand (default: two-handed)")
    p.add_argument("--iterations", type=int, metavar="N", help="LBFGS iterations per stage (default: the preset's, 30)")
    p.add_argument("--image-size", metavar="WxH", help="image size for keypoint-only inputs that do not record it")
    p.add_argument("--model", metavar="NPZ", help="SMPL-X model file (default: $DEXAVATAR_SMPLX_MODEL, else the open model)")
    p.add_argument("--prior-budget", default="quick", choices=["tiny", "quick", "fit", "full"],
                   help="training budget of a prior checkpoint that is missing or was trained with a smaller "
                        "budget (default: quick)")
    p.add_argument("--free-orientation", action="store_true",
                   help="let the method preset free the global orientation in the fit (default: held where the "
                        "torso stage of the initialisation put it, upright unless the torso shows a lean)")
    p.add_argument("--keypoints", metavar="FILE",
                   help="keypoints for VIDEO's frames instead of MediaPipe, e.g. the OpenPose *_keypoints.json "
                        "of one image (BODY25 + hands + face)")
    p.add_argument("--offimage-keypoints", default="error", choices=["error", "drop"],
                   help="keypoints far outside the image: fail naming the frame (default), or give them "
                        "confidence 0 (as dexavatar fit)")
    p.add_argument("--no-hand-fallback", action="store_true",
                   help="do not look for the hands Holistic misses with MediaPipe Hands (frame and wrist crop) "
                        "nor bridge short gaps")
    shape = p.add_mutually_exclusive_group()
    shape.add_argument("--fit-shape", dest="fit_shape", action="store_true", default=None,
                       help="fit one body shape (betas) for the whole clip with the camera depth (the default)")
    shape.add_argument("--no-fit-shape", dest="fit_shape", action="store_false",
                       help="keep the body shape at the mean")
    p.add_argument("--whole-body", default="auto", choices=["auto", "on", "off"],
                   help="fit the hips and legs: auto (default) when hips, knees and ankles are detected with "
                        "confidence (camera depth from the torso height too, the generic full-body prior); "
                        "off: the paper's upper-body treatment")
    p.add_argument("--schedule", choices=["frame", "sequence"],
                   help="fit schedule: 'frame' (frame after frame, the paper protocol) or 'sequence' (windows of "
                        "--window frames fitted jointly); default: the preset's sequence, else fit_video's "
                        "VIDEO_SCHEDULE_DEFAULT")
    p.add_argument("--window", type=int, metavar="W", help="frames per window of --schedule sequence (0: the whole clip)")
    p.add_argument("--no-shipped-priors", action="store_true",
                   help="train a missing prior instead of using the one shipped with the kit")
    p.add_argument("--no-videos", action="store_true", help="skip overlay.mp4 and side_by_side.mp4")
    p.add_argument("--no-export", action="store_true", help="skip meshes/ (OBJ) and avatar.glb")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bars")
    return p


def _fmt(x, unit=""):
    return "n/a" if x is None else f"{x:.1f}{unit}"


def run(args: argparse.Namespace) -> int:
    """Run ``fit-video``; prints a short summary; returns the exit code (0)."""
    from dexavatar.video.fit_video import fit_video

    if args.max_frames is not None and args.max_frames < 1:
        raise ValueError(f"--max-frames expects a positive number, got {args.max_frames}")
    if args.stride < 1:
        raise ValueError(f"--stride expects a positive number, got {args.stride}")
    overrides = None
    if args.iterations is not None:
        if args.iterations < 1:
            raise ValueError(f"--iterations expects a positive number, got {args.iterations}")
        overrides = {"lbfgs": {"iterations": int(args.iterations)}}
    model = None
    if args.model:
        from dexavatar.body_model import load_body_model

        if not Path(args.model).expanduser().is_file():
            raise FileNotFoundError(f"--model {args.model}: no such file")
        model = load_body_model(args.model)
    fit = fit_video(args.video, out=args.out, method=args.method, body_model=model, max_frames=args.max_frames,
                    stride=args.stride, one_handed=True if args.one_handed else None,
                    progress=not args.no_progress, export=not args.no_export, videos=not args.no_videos,
                    image_size=parse_image_size(args.image_size), method_overrides=overrides,
                    train_if_missing=args.prior_budget, free_orientation=bool(getattr(args, "free_orientation", False)),
                    keypoints=getattr(args, "keypoints", None),
                    hand_fallback=not getattr(args, "no_hand_fallback", False),
                    fit_shape=getattr(args, "fit_shape", None), whole_body=getattr(args, "whole_body", "auto"),
                    schedule=getattr(args, "schedule", None), window=getattr(args, "window", None),
                    shipped_priors=not getattr(args, "no_shipped_priors", False),
                    overwrite=bool(getattr(args, "overwrite", False)),
                    offimage_keypoints=getattr(args, "offimage_keypoints", "error"))
    r = fit.report
    spf, rep = r["seconds_per_frame"], r["reprojection_px"]
    print(f"{fit.name}: {r['frames']} frames ({r['image_size'][0]}x{r['image_size'][1]}, {r['fps']:.1f} fps), "
          f"detection {spf['detection']:.2f} s/frame, fit {spf['fit']:.2f} s/frame (+ init {spf['init']:.2f}; "
          f"schedule {r['schedule']['schedule']}"
          + (f", windows of {r['schedule']['window'] or 'all'}" if r["schedule"]["window"] is not None else "") + ")")
    print(f"reprojection (conf > {r['reprojection_min_conf']}): all {_fmt(rep['all'], ' px')}, "
          f"body {_fmt(rep['body'], ' px')}, hands {_fmt(rep['hands'], ' px')}")
    print(f"body parts fitted: {' + '.join(r['body_parts'])} ({r['body_parts_reason']})")
    io = r.get("input_orientation")
    if io and io.get("applied"):
        what = (f"EXIF orientation {io['exif_orientation']} ({io['meaning']})" if io["kind"] == "exif"
                else f"rotation tag {io['rotation_deg']:.0f} degrees")
        print(f"input orientation: {what} applied, {io['size'][0]}x{io['size'][1]}")
    hands = r.get("hands")
    if hands:
        d = hands["detection_rate"]
        print("hands found (share of frames): " + "; ".join(
            f"{s} {100 * d['holistic'][s]:.0f} % Holistic -> {100 * d['after_fallback'][s]:.0f} % with MediaPipe Hands "
            f"-> {100 * d['after_bridging'][s]:.0f} % bridged (wrist in view {100 * hands['wrist_in_view'][s]:.0f} %)"
            for s in ("left", "right")))
    if r["shape"]["enabled"]:
        sh = r["shape"]
        print(f"body shape fitted for the clip: height {sh['height_m']:.2f} m (mean shape {sh['height_m_mean_shape']:.2f} m)")
    o = r["orientation"]
    print(f"tilt from upright: median {o['tilt_median_deg']:.1f}, max {o['tilt_max_deg']:.1f} degrees; "
          f"turn from the camera: median {o['yaw_abs_median_deg']:.1f} degrees "
          f"(orientation {'held from the torso stage' if o['held'] else 'free in the fit'})")
    flagged = r["flagged_frames"]
    if flagged:
        counts = ", ".join(f"{k} {v}" for k, v in sorted(r["flag_counts"].items()))
        print(f"flagged frames: {len(flagged)} of {r['frames']} ({counts})")
    if r["decision"].get("used"):
        print(f"one-handed: dominant hand {r['decision']['used']} ({r['decision'].get('rule')})")
    print(f"outputs: {fit.out} ({', '.join(r.get('files', []))})")
    q = r["fit_quality"]
    if q["bad_fit"]:
        import sys

        print(f"warning: {q['warning']}", file=sys.stderr)
    return 0

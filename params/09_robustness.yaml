# 09_robustness: Supp. 7 (qualitative in the paper), quantified from images: each evaluation frame is
# rendered, corrupted (motion blur along the frame's image motion / patches over the hands and face /
# sensor noise; dexavatar.synthetic.corruption.IMAGE_LEVELS), MediaPipe detects the keypoints on it, the
# simulated regressors degrade with the same level, and SMPLify-X, EVA*-like and DexAvatar are fitted.
# Each frame is rendered once and shared by every corruption; detections are cached under
# results/detections/robustness, so a rerun only fits (timings: docs/performance.md).
# quick: 4 signs x 6 frames (240 detected frames), fits at levels 0 and 3 only (4 sets x 3 presets x 24
# frames = 288 frame fits); levels 1-2 are detection-only there. full: 15 signs x 30 frames, fits at
# every level (10 sets; hours on a CPU).
# corruption_source: keypoints runs the cheaper keypoint-level corruptions (no render, no MediaPipe).
body_model_path: ""
source: ""            # a real source cannot be corrupted: only level 0 is scored on it
eval_profile: quick
methods: [smplifyx, eva_like, dexavatar]
corruption_source: image
kinds: [blur, occlusion, noise]
levels: [0, 1, 2, 3]
fit_levels: []        # empty: every level
robust_signs: 4
robust_frames: 6
region: UBody(-F)
panel_sign: 0
reuse: true
lbfgs_iterations: 0
prior_training: fit
profiles:
  quick: {eval_profile: quick, levels: [0, 1, 2, 3], fit_levels: [0, 3], robust_signs: 4, robust_frames: 6, prior_training: fit}
  full: {eval_profile: full, levels: [0, 1, 2, 3], fit_levels: [], robust_signs: 15, robust_frames: 30, prior_training: full}

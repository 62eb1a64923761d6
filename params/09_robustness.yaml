# 09_robustness: Supp. 7 (qualitative in the paper), quantified from images: each evaluation frame is
# rendered, corrupted (motion blur along the frame's image motion / patches over the hands and face /
# sensor noise; dexavatar.data.image_corruption.IMAGE_LEVELS), MediaPipe detects the keypoints on it, the
# simulated regressors degrade with the same level, and SMPLify-X, EVA*-like and DexAvatar are fitted.
# Measured on 2 shared cores (this branch): MediaPipe Holistic ~0.09-0.22 s a 514x300 frame (mean ~0.14),
# rendering ~0.05-0.09 s a frame (once per frame, shared by every corruption); detections are cached
# under results/detections/robustness, so a rerun only fits. Detection of the quick set (4 signs x 8
# frames, 3 kinds x levels 1-3 + level 0 = 320 frames): ~60 s with rendering and set generation.
# quick: fits at levels 0 and 3 only (4 sets x 3 presets x 32 frames); levels 1-2 are detection-only.
# full: 15 signs x 30 frames, fits at every level (10 sets; hours on a CPU).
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
robust_frames: 8
region: UBody(-F)
panel_sign: 0
reuse: true
lbfgs_iterations: 0
prior_training: fit
profiles:
  quick: {eval_profile: quick, levels: [0, 1, 2, 3], fit_levels: [0, 3], robust_signs: 4, robust_frames: 8, prior_training: fit}
  full: {eval_profile: full, levels: [0, 1, 2, 3], fit_levels: [], robust_signs: 15, robust_frames: 30, prior_training: full}

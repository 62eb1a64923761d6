# 09_robustness: Supp. 7 (qualitative in the paper), quantified: TR-V2V against blur / occlusion /
# noise severity for SMPLify-X, EVA*-like and DexAvatar on a smaller synthetic set.
# quick: 4 signs x 6 frames, levels 0 and 2 (level 0 shared by the kinds: 4 sets x 3 presets x 24
# frames, ~3 min on 2 cores). full: 15 signs x 30 frames, levels 0-3 (10 sets; hours on a CPU).
body_model_path: ""
source: ""            # a real source cannot be corrupted: only level 0 is scored on it
eval_profile: quick
methods: [smplifyx, eva_like, dexavatar]
kinds: [blur, occlusion, noise]
levels: [0, 2]
robust_signs: 4
robust_frames: 5
region: UBody(-F)
panel_sign: 0
reuse: true
lbfgs_iterations: 0
prior_training: fit
profiles:
  quick: {eval_profile: quick, levels: [0, 2], robust_signs: 4, robust_frames: 5, prior_training: fit}
  full: {eval_profile: full, levels: [0, 1, 2, 3], robust_signs: 15, robust_frames: 30, prior_training: full}

# 07_ablation_body_prior: paper Table 2 (BP_u / BP_f / BP_f+bio, plus no biomech in fitting).
# Same evaluation source as 06 for the same profile: DexAvatar (= BP_f+bio) is reused from 06.
# quick: 16 signs x 16 frames; 3 new fits, and 6 more for the seeds 1-2 of BP_u / BP_f / BP_f+bio.
body_model_path: ""
source: ""
eval_profile: quick
eval_signs: 0          # 0: the profile number (quick: 16 signs, 4 one-handed)
eval_frames: 0         # 0: the profile number (quick: 16 frames per sign)
methods: [dexavatar_bp_u, dexavatar_bp_f, dexavatar_bp_f_bio, dexavatar_no_biomech]
reuse: true
lbfgs_iterations: 0
prior_training: fit
prior_seeds: [0, 1, 2]          # training seeds of each body-prior variant (0: the unseeded checkpoint)
seeded_methods: [dexavatar_bp_u, dexavatar_bp_f, dexavatar_bp_f_bio]
profiles:
  quick: {eval_profile: quick, prior_training: fit}
  full: {eval_profile: full, prior_training: full}

# 08_ablation_hand_prior: paper Table 3 (HP_u / HP_f / HP_f+bio with SignBPoser) and Supp. Table S3
# (the same with the VPoser-like body prior). Same source as 06: HP_f+bio (= DexAvatar) is reused.
# quick: 16 signs x 16 frames; 5 new fits.
body_model_path: ""
source: ""
eval_profile: quick
eval_signs: 0          # 0: the profile number (quick: 16 signs, 4 one-handed)
eval_frames: 0         # 0: the profile number (quick: 16 frames per sign)
methods: [dexavatar_hp_u, dexavatar_hp_f, dexavatar_hp_f_bio]
vposer_methods: [dexavatar_vposer_hp_u, dexavatar_vposer_hp_f, dexavatar_vposer_hp_f_bio]
reuse: true
lbfgs_iterations: 0
prior_training: fit
profiles:
  quick: {eval_profile: quick, prior_training: fit}
  full: {eval_profile: full, prior_training: full}

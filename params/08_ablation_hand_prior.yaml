# 08_ablation_hand_prior: paper Table 3 (HP_u / HP_f / HP_f+bio with SignBPoser) and Supp. Table S3
# (the same with the VPoser-like body prior). Same source as 06: HP_f+bio (= DexAvatar) is reused.
# quick: 16 signs x 16 frames; 5 new fits, and 6 more for the seeds 1-2 of HP_u / HP_f / HP_f+bio (Table 3).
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
prior_seeds: [0, 1, 2]          # training seeds of each hand-prior variant of Table 3 (0: the unseeded checkpoint)
seeded_methods: [dexavatar_hp_u, dexavatar_hp_f, dexavatar_hp_f_bio]
vposer_prior_seeds: [0]         # Table S3: the seeded hand priors with the VPoser-like body prior (quick: seed 0 only, for time)
profiles:
  quick: {eval_profile: quick, prior_training: fit}
  full: {eval_profile: full, prior_training: full, vposer_prior_seeds: [0, 1, 2]}

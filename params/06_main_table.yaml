# 06_main_table: paper Table 1 (TR-V2V per region and method, beside the paper's rows).
# quick: the quick evaluation profile (8 signs x 10 frames = 80 frames; 4 presets, ~2.5 min of fitting on 2 cores).
body_model_path: ""
source: ""            # real data: an SGNify-layout folder with detector outputs and gt_meshes per sign
eval_profile: quick
eval_signs: 0          # 0: the profile number (quick: 8 signs, 2 one-handed)
eval_frames: 0         # 0: the profile number (quick: 8 frames per sign)
methods: [init_only, smplifyx, eva_like, dexavatar]
overlay_sign: 0
reuse: true
lbfgs_iterations: 0   # 0 = the presets' own
prior_training: fit # budget for a prior checkpoint that 03/04 have not written
profiles:
  quick: {eval_profile: quick, prior_training: fit}
  full: {eval_profile: full, prior_training: full}

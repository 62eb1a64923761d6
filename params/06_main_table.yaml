# 06_main_table: paper Table 1 (TR-V2V per region and method, beside the paper's rows).
# quick: the quick evaluation profile (16 signs, 4 one-handed, x 16 frames = 256 frames; 4 presets, 3 fitted).
body_model_path: ""
source: ""            # real data: an SGNify-layout folder with detector outputs and gt_meshes per sign
eval_profile: quick
eval_signs: 0          # 0: the profile number (quick: 16 signs, 4 one-handed)
eval_frames: 0         # 0: the profile number (quick: 16 frames per sign)
methods: [init_only, smplifyx, eva_like, dexavatar]
overlay_sign: 0
reuse: true
lbfgs_iterations: 0   # 0 = the presets' own
prior_training: fit # budget for a prior checkpoint that 03/04 have not written
profiles:
  quick: {eval_profile: quick, prior_training: fit}
  full: {eval_profile: full, prior_training: full}

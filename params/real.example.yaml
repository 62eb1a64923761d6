# Pointing the kit at real data: copy this file, fill in the paths you have, and pass it to a
# notebook (`dexavatar run 06_main_table --params params/real.yaml`) or merge the keys you need
# into its own parameter file. Every key below is optional; an empty value keeps the embedded
# default (the open body model, the synthetic corpora, the synthetic evaluation set).
# A notebook only reads the keys it declares; `dexavatar run` rejects keys a notebook does not
# have, so keep in a copy only the keys of the notebook you run (they are listed per notebook).

# -- every notebook ------------------------------------------------------------------------------
# The licensed SMPL-X model (SMPL-X v1.1 SMPLX_NEUTRAL.npz from https://smpl-x.is.tue.mpg.de).
# Same as exporting DEXAVATAR_SMPLX_MODEL=/path/to/SMPLX_NEUTRAL.npz.
body_model_path: ""

# -- 01_body_filtering, 02_hand_rectification, 03_train_prior, 04_prior_sweeps ---------------------
# A folder of AMASS-style .npz (SMPL-H poses (T, 156) or SMPL-X (T, 165)); SMPL-X parameter .npz
# and SignAvatars-style .pkl files are read too. Body: SignAvatars / How2Sign SMPL-X fits; hands:
# the mocap fingerspelling set; generic prior: AMASS / CMU.
corpus_path: ""

# -- 05_fit_sign, 06_main_table, 07_ablation_body_prior, 08_ablation_hand_prior, 09_robustness ---
# The SGNify evaluation set in its layout, with the detector outputs added per sign:
#   <source>/signs.txt, <source>/segment.json                       (from the released code's data/)
#   <source>/<sign>/images/<frame:06d>.png                          frames (optional, for overlays)
#   <source>/<sign>/gt_meshes/<frame:06d>.obj                       ground-truth SMPL-X meshes
#   <source>/<sign>/keypoints/                                      COCO-WholeBody 133 keypoints:
#        MMPose --save-predictions JSON, Sapiens JSON per frame, or an OpenPose JSON folder
#   <source>/<sign>/smplerx/smplx/<frame:05d>_<box>.npz, meta/      SMPLer-X inference outputs
#   <source>/<sign>/hamer/<frame:06d>.npz                           HaMeR hand results (optional)
# (dexavatar.fitting.observations.load_observations documents each file.)
source: ""

# 01_body_filtering: the body filter (paper §3.2.1) on the embedded synthetic body corpus.
# Real data: corpus_path = a folder of AMASS-style .npz files (SMPL-H 156 or SMPL-X layouts).
body_model_path: ""
corpus_path: ""
corpus_profile: quick
limits: released          # or clinical, or a path to your own table (params/limits/ layout)
n_render: 4
seed: 0
eval_profile: quick      # the evaluation set whose true poses the premise check judges
profiles:
  quick:
    corpus_profile: quick
    eval_profile: quick
  full:
    corpus_profile: full
    eval_profile: full

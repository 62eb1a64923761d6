# 02_hand_rectification: the hand rectifier (paper §3.2.2) on the embedded synthetic hand corpus.
# Real data: corpus_path = a folder of AMASS-style .npz files with hand poses.
body_model_path: ""
corpus_path: ""
corpus_profile: quick
limits: kit               # or manotorch, known, clinical, or a path to your own table
n_render: 3
eval_profile: quick      # the evaluation set whose true poses the premise check judges
profiles:
  quick:
    corpus_profile: quick
    eval_profile: quick
  full:
    corpus_profile: full
    eval_profile: full

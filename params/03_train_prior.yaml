# 03_train_prior: one prior configuration (paper §3.3). The reproduce run trains the
# configurations later notebooks use; see params/04_prior_sweeps.yaml for the S1/S2 grids.
body_model_path: ""
kind: body            # body (SignBPoser), hand (SignHPoser), generic (VPoser-like)
variant: f            # u, f, f+bio
latent_dim: 33
biomech_weight: 1.5
corpus_path: ""       # real data: a folder of AMASS-style .npz
corpus_profile: quick
training: quick
seed: 0
n_render: 4
premise_variants: [u, f]   # the data variants the premise check trains and compares (generic: [u])
eval_profile: quick
profiles:
  quick: {training: quick, corpus_profile: quick, eval_profile: quick}
  full: {training: full, corpus_profile: full, eval_profile: full}

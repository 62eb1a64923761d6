# 04_prior_sweeps: Supp Tables S1 (body) and S2 (hand) by running 03_train_prior over the grids.
kinds: [body, hand]
latents_body: [31, 32, 33]
latents_hand: [22, 23, 24]
variants: [u, f, f+bio]
biomech_weights: [0.5, 1.5, 2.5]
corpus_path: ""
corpus_profile: quick
training: quick
design: full          # full: the paper grid; one_factor: each factor around the default (quick profile)
profiles:
  quick: {training: quick, corpus_profile: quick, design: one_factor}
  full: {training: full, corpus_profile: full}

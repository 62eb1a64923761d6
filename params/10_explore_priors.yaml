# 10_explore_priors: samples, latent traversals and interpolations of the trained priors.
body_model_path: ""
body_variant: f
body_latent: 33
hand_variant: f+bio
hand_latent: 23
n_samples: 6
traverse_dims: [0, 1, 2]
seed: 0

# 10_explore_priors: samples, latent traversals and interpolations of the trained priors.
body_model_path: ""
body_variant: f
body_latent: 33
hand_variant: f+bio
hand_latent: 23
n_samples: 6
traverse_dims: [0, 1, 2]
seed: 0
# classroom (the notebook's defaults, what JupyterLab runs): a checkpoint of at least the fit budget,
# else the shipped prior (no training); quick / full (make reproduce): the fit-budget checkpoints the
# run trained (05, 07), never the shipped ones
profiles:
  classroom: {prior_budget: fit, shipped_priors: true}
  quick: {prior_budget: fit, shipped_priors: false}
  full: {prior_budget: fit, shipped_priors: false}

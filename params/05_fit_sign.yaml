# 05_fit_sign: one sign fitted by two presets (paper §3.4).
body_model_path: ""
source: ""            # real data: an SGNify-layout folder with detector outputs per sign
eval_profile: quick
sign: 0
methods: [eva_like, dexavatar]
reuse: true
turntable_views: 8
# classroom (the notebook's defaults, what JupyterLab runs): the shipped priors, the stage trace on
# the tiny set (minutes on a 2-core laptop); quick / full (make reproduce): priors trained by the run,
# the stage trace on the sign's own set (the fits notebook 06 scores)
profiles:
  classroom: {eval_profile: quick, trace_profile: tiny, shipped_priors: true}
  quick: {eval_profile: quick, trace_profile: "", shipped_priors: false}
  full: {eval_profile: full, trace_profile: "", shipped_priors: false}

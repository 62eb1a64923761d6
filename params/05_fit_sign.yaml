# 05_fit_sign: one sign fitted by two presets (paper §3.4).
body_model_path: ""
source: ""            # real data: an SGNify-layout folder with detector outputs per sign
eval_profile: quick
sign: 0
methods: [eva_like, dexavatar]
reuse: true
turntable_views: 8
profiles:
  quick: {eval_profile: quick}
  full: {eval_profile: full}

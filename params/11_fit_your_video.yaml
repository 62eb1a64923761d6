# 11_fit_your_video: fit the DexAvatar pipeline to a video on a CPU (MediaPipe keypoints,
# regressor-free initialisation, DexAvatar fit, overlays). Put your own clip in `video`.
video: ""             # empty: a short clip rendered from the open model
body_model_path: ""
method: dexavatar
max_frames: 8         # 0: every frame
stride: 1
one_handed: false
iterations: 10
demo_frames: 8
train_if_missing: fit      # a weaker checkpoint (e.g. the tiny ones notebook 10 trains) gives way to the shipped priors
n_strip: 6
footage_framings: [webcam, selfie, upper]   # the footage benchmark's framings (whole: needs the generic prior, trained on first use)
footage_scripts: [face]                             # its sign scripts (face, two_hands, fast)
footage_frames: 24                                  # frames of each clip (0: whole clips)
profiles:
  classroom: {max_frames: 8, iterations: 10, demo_frames: 8}   # the notebook's defaults (JupyterLab)
  quick: {max_frames: 8, iterations: 10, demo_frames: 8}
  full: {max_frames: 0, iterations: 30, demo_frames: 16, footage_framings: [webcam, selfie, upper, whole], footage_scripts: [face, two_hands, fast], footage_frames: 0}

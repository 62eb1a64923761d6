# DexAvatar (paper §3.4): sign-language priors, temporal term, interpenetration, body and hand
# biomechanics; the released 3-stage schedule (DESIGN §4.6, from the released code's config).
# Kit additions: the hand biomech term (the paper's L_hbiomech, absent from the released code), and
# latents started at the regressor's pose (its posterior mean, latent_init: encode) instead of zero:
# the released code runs up to 30 x 30 LBFGS iterations a stage on a GPU, the kit's CPU budget is
# 30 a stage, from which a zero start does not reach the regressor's neighbourhood (measured on the
# synthetic set: UBody(-F) 45.9 mm from zero vs 29.2 mm encoded, 6 signs x 6 frames).
# Head points (nose, eyes, ears, COCO 0-4) follow body_joints [0.5, 1.0, 1.5] like every
# OpenPose body keypoint in SMPLify-X's code (which the released code is built on); before, the
# kit gave them the face weights [1, 1, 2]. Not yet re-measured on the quick set (the fitting
# priors were still training on the shared machine when this changed).
# Left as the kit had them, not yet measured against the released choice: camera_init off (the
# released code keeps orientation / translation from the regressor); hand_free both (the released
# code frees only the dominant hand of one-handed signs: hand_free: dominant); the init term is
# L1 on all parts (the released hand init term is robustified, GMoF); 30 LBFGS iterations a stage.
label: DexAvatar
description: SignBPoser + SignHPoser (f+bio), temporal, L_pen, body + hand biomech, Hand Decision Maker
body_prior: signbposer_f+bio_z33_b1.5
hand_prior: signhposer_f+bio_z23_b1.5
free: [body, hands]          # the released choice: latents only; add global_orient, transl to free them
temporal: true
warm_start: true
latent_init: encode
one_handed: decision
decision: track      # kit change (issue 11): the released rule (decision: released) scores the wrists'
                     # motion on the fitted frames only and sends ties to the left hand; 'track' decides
                     # on the sign's whole detected track, then the higher, then the more confident wrist.
                     # Right on the one-handed signs (fitting_runs.decision_report): quick set (8 frames)
                     # released 0/2, track 2/2; quick grown to 16 signs / 4 one-handed: released 1/4,
                     # track 4/4; full set at 8 frames: released 9/15, track 15/15; full set at 50
                     # frames: both 15/15. All track verdicts came from the motion step (the fallbacks
                     # did not fire on these sets; the track rule on the 8-frame window alone: 0/2 quick).
hand_target: hamer
sigma_px: 100
biomech_mode: linear_mean
weights:
  data: 1
  init_body_core: 1200
  init_body_rest: 1200
  init_lhand: 1200
  init_rhand: 1200
  body_prior: 4.78
  hand_prior: [0, 4.78, 4.78]
  body_joints: [0.5, 1.0, 1.5]
  hand_joints: [0.5, 1.5, 2.5]
  face_joints: [1, 1, 2]
  collision: [0.5, 1.0, 1.5]
  shape: 5
  temporal: 2000
  body_biomech: 100
  hand_biomech: 100

# DexAvatar (paper §3.4): sign-language priors, temporal term, interpenetration, body and hand
# biomechanics; the released 3-stage schedule (from the released code's config).
# Kit additions: the hand biomech term (the paper's L_hbiomech, absent from the released code).
# Kit deviations, each measured (docs/decisions.md, "Fitting presets"): latents start at the
# regressor's pose (latent_init: encode; the kit's CPU budget of 30 iterations a stage does not get
# there from zero); the hands' init term is L1 like the body's (hand_init_sigma > 0 gives the
# released Geman-McClure, whose scale the released configuration does not give); one
# optimizer.step of 30 LBFGS iterations a stage (lbfgs.steps: 30 is the released outer loop, up to
# 30x the cost, within noise); the Hand Decision Maker's whole-track rule.
# Head points (nose, eyes, ears, COCO 0-4) follow body_joints like every OpenPose body keypoint in
# SMPLify-X's code, on which the released code is built.
# Released choices kept: camera_init off (orientation / translation from the regressor);
# hand_free: dominant (one-handed signs free only the dominant hand's latent; within noise of both).
label: DexAvatar
description: SignBPoser + SignHPoser (f+bio), temporal, L_pen, body + hand biomech, Hand Decision Maker
body_prior: signbposer_f+bio_z33_b1.5
hand_prior: signhposer_f+bio_z23_b1.5
free: [body, hands]          # the released choice: latents only; add global_orient, transl to free them
temporal: true
schedule: frame      # the released protocol: frame after frame, each frame pulled to the previous frame's
                     # fixed fit (the paper's). `schedule: sequence` + `window: W` fits windows of W frames as
                     # one joint problem, the temporal term live between neighbours inside the window
                     # (dexavatar_sequence.yaml; fit-video's choice: VIDEO_SCHEDULE_DEFAULT)
warm_start: true
latent_init: encode
one_handed: decision
hand_free: dominant
decision: track      # kit rule: the released one (decision: released) scores the wrists' motion on the
                     # fitted frames only and sends ties to the left hand; 'track' decides on the sign's
                     # whole detected track, then the higher, then the more confident wrist (right on
                     # every one-handed sign of the quick and full sets; docs/decisions.md)
hand_target: hamer
penetration:
  refresh: 16        # re-detect the colliding pairs every 16 evaluations (the kit default 10; the released
                     # code detects at every evaluation, on a GPU): about twice a stage of 30 iterations,
                     # within about 1 % of refresh 10 and faster (docs/decisions.md)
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

# DexAvatar (paper §3.4): sign-language priors, temporal term, interpenetration, body and hand
# biomechanics; the released 3-stage schedule (from the released code's config).
# Kit additions: the hand biomech term (the paper's L_hbiomech, absent from the released code), and
# latents started at the regressor's pose (its posterior mean, latent_init: encode) instead of zero:
# the released code runs up to 30 x 30 LBFGS iterations a stage on a GPU, the kit's CPU budget is
# 30 a stage, from which a zero start does not reach the regressor's neighbourhood (measured on the
# synthetic set: UBody(-F) 45.9 mm from zero vs 29.2 mm encoded, 6 signs x 6 frames).
# Head points (nose, eyes, ears, COCO 0-4) follow body_joints [0.5, 1.0, 1.5] like every
# OpenPose body keypoint in SMPLify-X's code (which the released code is built on); before, the
# kit gave them the face weights [1, 1, 2].
# Released choices kept: camera_init off (orientation / translation from the regressor);
# hand_free: dominant (one-handed signs free only the dominant hand's latent), which the kit had at
# both: measured on the quick set (16 signs x 16 frames, paired bootstrap over signs) dominant -
# both = +0.03 [-0.05, +0.11] mm UBody(-F), -0.00 [-0.03, +0.02] LHand, -0.03 [-0.06, +0.01] RHand:
# within noise, so the released choice.
# Kit deviations, each measured: latents start at the regressor's pose (above); the hands' init
# term is L1 like the body's (the released hand term is robustified, hand_init_sigma > 0 gives
# Geman-McClure; its scale is not in the released configuration, see the issue-11 note for the
# measurement); one optimizer.step of 30 LBFGS iterations a stage (lbfgs.steps: 30 is the
# released outer loop, up to 30x the cost on a CPU).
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
decision: track      # kit change (issue 11): the released rule (decision: released) scores the wrists'
                     # motion on the fitted frames only and sends ties to the left hand; 'track' decides
                     # on the sign's whole detected track, then the higher, then the more confident wrist.
                     # Right on the one-handed signs (fitting_runs.decision_report): quick set (8 frames)
                     # released 0/2, track 2/2; quick grown to 16 signs / 4 one-handed: released 1/4,
                     # track 4/4; full set at 8 frames: released 9/15, track 15/15; full set at 50
                     # frames: both 15/15. All track verdicts came from the motion step (the fallbacks
                     # did not fire on these sets; the track rule on the 8-frame window alone: 0/2 quick).
hand_target: hamer
penetration:
  refresh: 16        # re-detect the colliding pairs every 16 evaluations (the kit default 10; the released
                     # code detects at every evaluation, on a GPU): about twice a stage of 30 iterations.
                     # Measured on the quick set (16 signs x 16 frames, paired bootstrap over signs, against
                     # refresh 10 of the code before): UBody(-F) +0.05 [-0.03, +0.13] mm, LHand +0.06
                     # [+0.02, +0.11], RHand +0.00 [-0.04, +0.04]; the fit 18 % faster (issue 13)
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

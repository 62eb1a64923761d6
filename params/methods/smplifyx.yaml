# SMPLify-X baseline (Pavlakos et al. 2019) with its own 5-stage schedule: the generic
# VPoser-like body prior, 5 stages, no sign-language priors, no temporal term, no biomechanics,
# no init supervision.
#
# Kept from SMPLify-X's code:
# - every keypoint at weight 1, the head points (nose, eyes, ears) included in every stage: its
#   face weights [0, 0, 0, 0, 2] scale only the face contour (COCO 23-90, which the open model
#   does not provide), never nose / eyes / ears (fitting.fit._coco_groups);
# - the camera initialisation before the pose stages (camera_init): depth by similar triangles
#   on the torso (shoulders, and hips where confident: upper-body footage has none), then global
#   orientation and translation fitted to those points with its depth term;
# - the 5-stage weights, a VPoser-like latent ~N(0, I) (the generic prior is trained for it:
#   E|mu|^2 20.8 train / 18.7 dev at latent 32, results/checkpoints/vposer_like_u_z32.pt metadata),
#   latents started at zero, shape free.
# Changed:
# - hands: no MANO PCA / GMM in the open world, so the hand pose is optimised directly with an
#   L2 pull to the mean (w² ‖θ − mean‖², the hand-prior weights);
# - global orientation and translation are NOT free in the pose stages (SMPLify-X's code keeps
#   them free): with six arm points and the head constraining the body, turning the body is the
#   cheapest way to bring the prior's mean arms onto wrists in front of the chest, and the free fit
#   turned every frame away (docs/decisions.md).
label: SMPLify-X
description: VPoser-like body prior, camera init on the torso, 5 stages, no sign priors, no temporal, no biomech
body_prior: vposer_like_u_z32
hand_prior: ""
free: [body, hands, betas]
camera_init:
  enabled: true
  points: [5, 6, 11, 12]     # shoulders, hips (OpenPose 2, 5, 9, 12 in SMPLify-X's code)
temporal: false
one_handed: "off"
weights:
  data: 1
  body_prior: [404, 404, 57.4, 4.78, 4.78]
  hand_prior: [404, 404, 57.4, 4.78, 4.78]
  shape: [100, 50, 10, 5, 5]
  body_joints: 1
  hand_joints: [0, 0, 0, 0.1, 2.0]
  face_joints: [0, 0, 0, 0, 2.0]
  collision: [0, 0, 0, 0.01, 1.0]

# SMPLify-X baseline (Pavlakos et al. 2019) as DESIGN §4.6 gives its schedule: the generic
# VPoser-like body prior, 5 stages, no sign-language priors, no temporal term, no biomechanics,
# no init supervision. Hands: no MANO PCA / GMM in the open world, so the hand pose is optimised
# directly with an L2 pull to the mean (w² ‖θ − mean‖², the hand-prior weights). Shape, global
# orientation and translation are free (SMPLify-X estimates them); they start from the regressor.
label: SMPLify-X
description: VPoser-like body prior, 5 stages, no sign priors, no temporal, no biomech
body_prior: vposer_like_u_z32
hand_prior: ""
free: [body, hands, betas, global_orient, transl]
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

# EVA*-like: SMPLify-X's schedule (smplifyx.yaml) with initialisation supervision from the
# regressors (body from SMPLer-X, hands from HaMeR) and one-handed handling (the Hand Decision
# Maker). No sign priors, no temporal term, no biomechanics.
#
# Kept from SMPLify-X (the base preset): head points at weight 1 in every stage, the 5-stage
# prior / shape / hand / face / collision weights, the generic VPoser-like prior (latent ~N(0, I)).
# Changed: latents start at the regressors' poses (latent_init: encode), orientation and
# translation stay the regressor's (not free), and no camera initialisation: it barely changes the
# end, moves the orientation away from the regressor's and costs more time.
# Body prior weight 4.78 in every stage instead of SMPLify-X's [404, 404, 57.4, 4.78, 4.78]:
# SMPLify-X's weights assume latents started at zero; EVA*-like starts from the encoded regressor
# pose, and 404² ‖z‖² erases that start in stage 1 (both measured: docs/decisions.md).
base: smplifyx
label: EVA*-like
description: SMPLify-X + init supervision (SMPLer-X body, HaMeR hands) + one-handed handling
free: [body, hands]
camera_init:
  enabled: false
latent_init: encode   # starts from the regressors' poses, as DexAvatar does
one_handed: decision
decision: track      # as dexavatar.yaml (accuracies in docs/decisions.md): the whole-track rule
                     # instead of the released code's fitted-frames motion rule with ambiguous -> left
hand_target: hamer
weights:
  body_prior: 4.78
  init_body_core: 1200
  init_body_rest: 1200
  init_lhand: 1200
  init_rhand: 1200

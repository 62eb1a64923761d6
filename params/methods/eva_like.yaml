# EVA*-like: SMPLify-X's schedule with initialisation supervision from the regressors (body from
# SMPLer-X, hands from HaMeR) and one-handed handling (the Hand Decision Maker). No sign priors,
# no temporal term, no biomechanics. Orientation / translation fixed from the regressor.
base: smplifyx
label: EVA*-like
description: SMPLify-X + init supervision (SMPLer-X body, HaMeR hands) + one-handed handling
free: [body, hands]
latent_init: encode   # starts from the regressors' poses, as DexAvatar does
one_handed: decision
decision: track      # as dexavatar.yaml (its comment has the measured accuracies): the whole-track rule
                     # instead of the released code's fitted-frames motion rule with ambiguous -> left
hand_target: hamer
weights:
  init_body_core: 1200
  init_body_rest: 1200
  init_lhand: 1200
  init_rhand: 1200

# EVA*-like: SMPLify-X's schedule (smplifyx.yaml) with initialisation supervision from the
# regressors (body from SMPLer-X, hands from HaMeR) and one-handed handling (the Hand Decision
# Maker). No sign priors, no temporal term, no biomechanics.
#
# Kept from SMPLify-X (the base preset): head points at weight 1 in every stage, the 5-stage
# prior / shape / hand / face / collision weights, the generic VPoser-like prior (latent ~N(0, I)).
# Changed: latents start at the regressors' poses (latent_init: encode), orientation and
# translation stay the regressor's (not free), and no camera initialisation. Measured on quick
# signs E000-E003 (32 frames; TR-V2V UBody(-F) / LHand / RHand mm; orientation median error):
#   camera init off: start 104.3 -> stage 1 354.5 -> end 110.7 / 16.2 / 30.2, 0.0 deg
#   camera init on:  start 104.1 -> stage 1 351.7 -> end 108.7 / 16.5 / 29.9, 5.5 deg
# The camera init changes the end by 2 mm, moves the orientation 5.5 deg away from the
# regressor's (exact on the synthetic set) and costs 6.5 vs 3.9 s / frame (shared CPU): off.
# Open: with SMPLify-X's 404² first-stage prior weight the encoded latent is pulled to zero in
# stage 1 (354 mm) and the fit ends WORSE than it starts (110.7 vs 104.3 mm), see the report.
base: smplifyx
label: EVA*-like
description: SMPLify-X + init supervision (SMPLer-X body, HaMeR hands) + one-handed handling
free: [body, hands]
camera_init:
  enabled: false
latent_init: encode   # starts from the regressors' poses, as DexAvatar does
one_handed: decision
hand_target: hamer
weights:
  init_body_core: 1200
  init_body_rest: 1200
  init_lhand: 1200
  init_rhand: 1200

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
# Body prior weight 4.78 in every stage instead of SMPLify-X's [404, 404, 57.4, 4.78, 4.78]:
# SMPLify-X's weights assume latents started at zero; EVA*-like starts from the encoded regressor
# pose, and 404² ‖z‖² erases that start in stage 1. Measured (camera init off, same signs):
#   [404, 404, 57.4, 4.78, 4.78]: start 104.3 -> stage 1 354.5 -> end 110.7 / 16.2 / 30.2 (worse than its start)
#   4.78 in every stage:          start 104.3 -> stage 1  80.7 -> end  82.3 / 15.6 / 23.2
# (results/exp/measure.py eva_nocam / eva_nocam_bp478; the start is the VPoser-like prior's
# reconstruction of the regressor pose, worse than the regressor itself.)
base: smplifyx
label: EVA*-like
description: SMPLify-X + init supervision (SMPLer-X body, HaMeR hands) + one-handed handling
free: [body, hands]
camera_init:
  enabled: false
latent_init: encode   # starts from the regressors' poses, as DexAvatar does
one_handed: decision
decision: track      # as dexavatar.yaml (its comment has the measured accuracies): the whole-track rule
                     # instead of the released code's fitted-frames motion rule with ambiguous -> left
hand_target: hamer
weights:
  body_prior: 4.78
  init_body_core: 1200
  init_body_rest: 1200
  init_lhand: 1200
  init_rhand: 1200

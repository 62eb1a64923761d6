# Table 2 extra row: DexAvatar without the biomech terms in fitting (the priors keep theirs).
base: dexavatar
label: DexAvatar, no biomech in fitting
weights:
  body_biomech: 0
  hand_biomech: 0

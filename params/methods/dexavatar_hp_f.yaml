# Table 3 ablation: DexAvatar with the hand prior trained on f data (body prior as DexAvatar).
base: dexavatar
label: HP_f
hand_prior: signhposer_f_z23

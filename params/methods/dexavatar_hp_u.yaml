# Table 3 ablation: DexAvatar with the hand prior trained on u data (body prior as DexAvatar).
base: dexavatar
label: HP_u
hand_prior: signhposer_u_z23

# Table 3 ablation: DexAvatar with the hand prior trained on f+bio data (body prior as DexAvatar).
base: dexavatar
label: HP_f+bio
hand_prior: signhposer_f+bio_z23_b1.5

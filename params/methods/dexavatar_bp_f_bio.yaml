# Table 2 ablation: DexAvatar with the body prior trained on f+bio data (hand prior as DexAvatar).
base: dexavatar
label: BP_f+bio
body_prior: signbposer_f+bio_z33_b1.5

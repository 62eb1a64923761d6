# Table 2 ablation: DexAvatar with the body prior trained on f data (hand prior as DexAvatar).
base: dexavatar
label: BP_f
body_prior: signbposer_f_z33

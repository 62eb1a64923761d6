# Table 2 ablation: DexAvatar with the body prior trained on u data (hand prior as DexAvatar).
base: dexavatar
label: BP_u
body_prior: signbposer_u_z33

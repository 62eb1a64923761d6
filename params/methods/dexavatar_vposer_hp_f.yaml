# Table S3 ablation: the VPoser-like generic body prior with the hand prior trained on f data.
base: dexavatar
label: HP_f (VPoser)
body_prior: vposer_like_u_z32
hand_prior: signhposer_f_z23

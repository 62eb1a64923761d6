# Table S3 ablation: the VPoser-like generic body prior with the hand prior trained on f+bio data.
base: dexavatar
label: HP_f+bio (VPoser)
body_prior: vposer_like_u_z32
hand_prior: signhposer_f+bio_z23_b1.5

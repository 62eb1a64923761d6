# DexAvatar with global orientation and translation freed (an option; the released
# code keeps them fixed from the regressor).
base: dexavatar
label: DexAvatar, free orient + transl
free: [body, hands, global_orient, transl]

# Body range of motion: the released DexAvatar code (smplifyx/body_constants.py); docs/conventions.md.
# The kit's default for the body filter and the body biomech terms.
name: released
description: Bounds of the released DexAvatar code.
source: DexAvatar released code, smplifyx/body_constants.py (paper §3.2.1, Supp §2)
convention: >-
  Intrinsic XYZ Euler angles (R = Rx Ry Rz), degrees, per joint in its anatomical frame
  (x along the bone as in the T-pose, see dexavatar.anatomy.frames). Shoulder x = internal(+) /
  external rotation, y = horizontal ad/abduction (L -y / R +y = adduction; the 0 cap forbids
  horizontal abduction behind the torso), z = elevation. Elbow y = flexion (L -y / R +y),
  x = pro/supination. Wrist y = radial/ulnar deviation, z = flexion/extension (L -z / R +z = flexion).
joints:
  left_shoulder:  {min: [-120, -130, -80], max: [90,   0, 80]}
  right_shoulder: {min: [-120,    0, -80], max: [90, 130, 80]}
  left_elbow:     {min: [-120, -160, -140], max: [90,   0, 140]}
  right_elbow:    {min: [-120,    0, -140], max: [90, 160, 140]}
  left_wrist:     {min: [-120,  -50, -90], max: [90,  50, 90]}
  right_wrist:    {min: [-120,  -50, -90], max: [90,  50, 90]}

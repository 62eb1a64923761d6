# Body range of motion from clinical norms, expressed in the kit's T-pose XYZ frame (docs/conventions.md).
# An alternative to the released-code table. Left rows = right rows with y and z negated
# (min and max swapped): the mirror rule.
name: clinical
description: Clinical range of motion (AAOS; Norkin & White), mapped to the T-pose XYZ frame.
source: >-
  AAOS / Norkin & White normal ROM: shoulder medial rotation 70, lateral 90,
  abduction 180 (from the T-pose: 90 up to overhead, 90 down to the side); horizontal adduction
  135 and horizontal abduction 45 (Norkin & White); elbow flexion 150, pronation and supination
  80 each; wrist flexion 80, extension 70, radial deviation 20, ulnar 30. Axes without a clinical
  figure (elbow z, wrist x: the elbow is a hinge, forearm rotation happens at the elbow joint)
  get a 15-degree tolerance (kit choice).
convention: same frame and signs as body_released.yaml.
joints:
  # shoulder: x [-90 lateral, +70 medial]; y horizontal: adduction 135 (L -y), abduction 45 (L +y)
  left_shoulder:  {min: [-90, -135, -90], max: [70,  45, 90]}
  right_shoulder: {min: [-90,  -45, -90], max: [70, 135, 90]}
  # elbow: x pronation/supination 80; y flexion 150 (L -y / R +y); z hinge tolerance
  left_elbow:     {min: [-80, -150, -15], max: [80,   0, 15]}
  right_elbow:    {min: [-80,    0, -15], max: [80, 150, 15]}
  # wrist: y radial (L -y) 20 / ulnar 30; z flexion (L -z) 80 / extension 70
  left_wrist:     {min: [-15, -20, -80], max: [15, 30, 70]}
  right_wrist:    {min: [-15, -30, -70], max: [15, 20, 80]}

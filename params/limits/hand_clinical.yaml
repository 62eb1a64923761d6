# Clinical hand ROM (eatonhand) in the kit's convention. Clinical tables give
# flexion/extension only; splay and twist take the kit default's tolerances.
name: clinical
description: Clinical ROM (eatonhand) for flexion; kit tolerances elsewhere.
source: eatonhand clinical ROM; twist/splay tolerances as hand_kit.yaml
convention: (twist, splay, bend) degrees, right-hand convention (left mirrored)
scale_mcp_splay_with_bend: false
joints:
  index1:  {min: [-10, -40, -45], max: [10,  5,  90]}
  index2:  {min: [-10,  -5,   0], max: [10,  5, 100]}
  index3:  {min: [-10,  -5,   0], max: [10,  5,  80]}
  middle1: {min: [-10, -20, -45], max: [10, 15,  90]}
  middle2: {min: [-10,  -5,   0], max: [10,  5, 100]}
  middle3: {min: [-10,  -5,   0], max: [10,  5,  80]}
  pinky1:  {min: [-10, -10, -45], max: [10, 45,  90]}
  pinky2:  {min: [-10,  -5,   0], max: [10,  5, 100]}
  pinky3:  {min: [-10,  -5,   0], max: [10,  5,  80]}
  ring1:   {min: [-10, -20, -45], max: [10, 20,  90]}
  ring2:   {min: [-10,  -5,   0], max: [10,  5, 100]}
  ring3:   {min: [-10,  -5,   0], max: [10,  5,  80]}
  thumb1:  {min: [-45, -60,   0], max: [45, 45,  45]}
  thumb2:  {min: [-10, -10,   0], max: [10, 10,  55]}
  thumb3:  {min: [-10,  -5, -20], max: [10,  5,  80]}

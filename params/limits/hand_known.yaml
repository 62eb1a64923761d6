# KNOWN-Hand (Zhang et al. 2024, constants.py) finger bounds in the kit's convention (docs/conventions.md),
# splay sign checked on the model (splay > 0 = ulnar). Twist: 0 +- 5 (a small tolerance);
# hinge splay of PIP/DIP: 0 +- 5. Thumb: KNOWN-Hand's CMC y [-90, 20] / z [-45, 45], MCP y [-100, 0],
# IP y [-90, 45] are MANO-axis rotations; mapped here to bend (y, flexion positive) and splay (z).
name: known
description: KNOWN-Hand bounds, with MCP splay scaled by flexion.
source: KNOWN-Hand constants.py (Zhang et al. 2024)
convention: (twist, splay, bend) degrees, right-hand convention (left mirrored)
scale_mcp_splay_with_bend: true
joints:
  index1:  {min: [-5, -40, -30], max: [5,  5,  90]}
  index2:  {min: [-5,  -5,   0], max: [5,  5, 110]}
  index3:  {min: [-5,  -5, -45], max: [5,  5,  90]}
  middle1: {min: [-5, -20, -20], max: [5, 15, 100]}
  middle2: {min: [-5,  -5,   0], max: [5,  5, 110]}
  middle3: {min: [-5,  -5, -20], max: [5,  5,  85]}
  pinky1:  {min: [-5, -10, -30], max: [5, 45, 100]}
  pinky2:  {min: [-5,  -5,   0], max: [5,  5, 100]}
  pinky3:  {min: [-5,  -5, -40], max: [5,  5,  90]}
  ring1:   {min: [-5, -20, -20], max: [5, 20,  90]}
  ring2:   {min: [-5,  -5,   0], max: [5,  5, 110]}
  ring3:   {min: [-5,  -5, -10], max: [5,  5,  80]}
  thumb1:  {min: [-5, -45, -20], max: [5, 45,  90]}
  thumb2:  {min: [-5,  -5,   0], max: [5,  5, 100]}
  thumb3:  {min: [-5,  -5, -45], max: [5,  5,  90]}

# Hand limits of the manotorch anatomy loss, in the kit's (twist, splay, bend)
# convention. Axes the source does not constrain are fixed at 0 (PIP/DIP are hinges).
name: manotorch
description: manotorch anatomy loss bounds.
source: manotorch anatomy loss
convention: (twist, splay, bend) degrees, right-hand convention (left mirrored)
scale_mcp_splay_with_bend: false
joints:
  index1:  {min: [0, -5, 0], max: [0, 5, 90]}
  index2:  {min: [0,  0, 0], max: [0, 0, 90]}
  index3:  {min: [0,  0, 0], max: [0, 0, 90]}
  middle1: {min: [0, -5, 0], max: [0, 5, 90]}
  middle2: {min: [0,  0, 0], max: [0, 0, 90]}
  middle3: {min: [0,  0, 0], max: [0, 0, 90]}
  pinky1:  {min: [0, -5, 0], max: [0, 5, 90]}
  pinky2:  {min: [0,  0, 0], max: [0, 0, 90]}
  pinky3:  {min: [0,  0, 0], max: [0, 0, 90]}
  ring1:   {min: [0, -5, 0], max: [0, 5, 90]}
  ring2:   {min: [0,  0, 0], max: [0, 0, 90]}
  ring3:   {min: [0,  0, 0], max: [0, 0, 90]}
  thumb1:  {min: [-45, -15, 0], max: [45, 45, 45]}
  thumb2:  {min: [0, -10, 0], max: [0, 10, 90]}
  thumb3:  {min: [0, 0, 0], max: [0, 0, 90]}

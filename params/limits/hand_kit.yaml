# Hand joint limits, the kit's default for the hand rectifier and the hand biomech terms.
# (twist, splay, bend) degrees in each joint's anatomical frame (dexavatar.anatomy.frames):
# bend > 0 = flexion towards the palm, splay > 0 = towards the little finger (ulnar), twist about
# the bone. One table serves both hands: the left hand's angles are mirrored into this convention.
#
# Why these numbers (docs/conventions.md, "Hand joint frames and limits"):
# - twist: fingers do not rotate about their bones; 0 +- 10 degrees is the tolerance for the
#   marker/retargeting noise of mocap (manotorch: twist 0).
# - MCP splay and bend: KNOWN-Hand's per-finger ranges (Zhang et al. 2024). Their splay signs
#   were checked numerically on the model (tests/test_anatomy.py): with splay > 0 = ulnar, the
#   index abducts 40 degrees radially and the little finger 45 degrees ulnarly, which is anatomy;
#   read in MANO's raw frame the same numbers would spread the index the wrong way.
# - PIP and DIP are hinges: splay 0 +- 5 tolerance; PIP bend KNOWN-Hand [0, 110] (pinky [0, 100]);
#   DIP bend [-10, 90]: clinical flexion 80 (eatonhand) + 10, and at most 10 of hyperextension
#   (KNOWN-Hand's -45 would let retargeting errors through).
# - thumb: manotorch's anatomy loss (CMC twist +-45, splay [-15, 45], bend [0, 45]; MCP splay +-10,
#   bend [0, 90]; IP bend [0, 90]) widened where a natural fist and a flat hand need it on the
#   model's frames: CMC splay down to -45 and bend to 70 (opposition), MCP hyperextension to -30
#   and IP hyperextension to -20 (clinically common; KNOWN-Hand allows MCP y [-100, 0] and IP 45).
name: kit
description: Kit default (manotorch + KNOWN-Hand + clinical; see the comments).
source: manotorch anatomy loss; KNOWN-Hand constants.py (Zhang et al. 2024); eatonhand clinical ROM
convention: (twist, splay, bend) degrees, right-hand convention (left mirrored), anatomical frames of dexavatar.anatomy.frames
scale_mcp_splay_with_bend: false   # KNOWN-Hand's (1 - min(bend, 70)/70) scaling of the MCP splay range
joints:
  index1:  {min: [-10, -40, -30], max: [10,  5,  90]}
  index2:  {min: [-10,  -5,   0], max: [10,  5, 110]}
  index3:  {min: [-10,  -5, -10], max: [10,  5,  90]}
  middle1: {min: [-10, -20, -20], max: [10, 15, 100]}
  middle2: {min: [-10,  -5,   0], max: [10,  5, 110]}
  middle3: {min: [-10,  -5, -10], max: [10,  5,  90]}
  pinky1:  {min: [-10, -10, -30], max: [10, 45, 100]}
  pinky2:  {min: [-10,  -5,   0], max: [10,  5, 100]}
  pinky3:  {min: [-10,  -5, -10], max: [10,  5,  90]}
  ring1:   {min: [-10, -20, -20], max: [10, 20,  90]}
  ring2:   {min: [-10,  -5,   0], max: [10,  5, 110]}
  ring3:   {min: [-10,  -5, -10], max: [10,  5,  90]}
  thumb1:  {min: [-45, -45,   0], max: [45, 45,  70]}
  thumb2:  {min: [-10, -10, -30], max: [10, 10,  90]}
  thumb3:  {min: [-10,  -5, -20], max: [10,  5,  90]}

# DexAvatar with the sequence schedule (fit-video's default): the same terms and weights as dexavatar.yaml,
# but the frames of a clip are fitted in windows of `window` frames, each window one joint LBFGS
# problem (torch LBFGS, strong Wolfe, over the window's summed loss) in which the temporal term
# pulls frame t's body pose towards frame t-1's pose *of the same batch* (differentiable, both
# neighbours act on a frame); the first frame of a window is pulled to the previous window's last
# fit, the clip's first frame to the regressor's pose. Windows are chained (not overlapping);
# `batch_size` packs windows of several signs into one batch (whole windows). Not the paper
# protocol (dexavatar.yaml, schedule: frame, which notebooks 05-09 use); measured against it in
# tests/benchmarks/measure_sequence_schedule.py (quick set) and bm_video_speed.py (fit-video).
base: dexavatar
label: DexAvatar (sequence)
description: DexAvatar with windows of frames fitted jointly (temporal term inside the window)
schedule: sequence
window: 16
batch_size: 16       # one 16-frame window per batch (what fit-video's single clip gives)
lbfgs:
  iterations: 60     # at the preset's 30 the hands fitted worse than frame after frame; at 60, with one
                     # window a batch, no region is worse (docs/decisions.md). Frame-after-frame batches all
                     # signs' frame t, so on a set of many signs it is the faster schedule; the sequence
                     # wins on one clip.

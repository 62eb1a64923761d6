# DexAvatar with the sequence schedule (issue 13): the same terms and weights as dexavatar.yaml,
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
  iterations: 60     # measured on the quick set (16 signs x 16 frames, paired bootstrap over signs,
                     # this preset - dexavatar, mm): at 30 iterations the hands were worse (LHand +0.88
                     # [+0.19, +1.52]); at 60: UBody(-F) -5.85 [-11.49, -1.10], LHand +0.54 [-0.10, +1.16],
                     # RHand -0.41 [-0.92, +0.05] (no worse); again after the faster fit of 11c4ba1 (L_pen
                     # refreshed every 16 evaluations): -5.69 [-11.64, -0.88], +0.61 [-0.04, +1.22], -0.46
                     # [-1.10, +0.15] (`measure_sequence_schedule.py --iterations 60 --batch 16`; with
                     # --batch 64, 4 windows a batch, LHand +0.71 [+0.01, +1.40] is worse: this preset keeps
                     # one window a batch). Frame-after-frame batches all signs' frame t,
                     # so on a set of many signs it is the faster schedule; the sequence wins on one clip.

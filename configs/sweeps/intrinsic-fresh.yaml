# The pre-registered experiment of docs/experiments.md on the fresh seeds 100-109: does the
# intrinsic reward discover double and triple strokes?  Settings, names and overrides as
# the protocol's table; every setting is compared with `ext` (the default baseline)
# except paper-progress (with paper-ext) and merged-progress (with merged-ext).
#   zrob sweep configs/sweeps/intrinsic-fresh.yaml --out results/intrinsic-fresh
#   zrob sweep --report results/intrinsic-fresh       (the tables again, no training)
# (from the repository root; the finished runs are kept in git, docs/sweep.md)
# 5 patterns x 12 settings x 10 seeds = 600 runs of N = 200, T = 25.
# configs/sweeps/intrinsic.yaml is the same grid on the tuning seeds 0-9; run this one
# once, untouched, only after the tuning is frozen (docs/experiments.md, "Seeds").
# Pattern paths are relative to this file.
name: intrinsic-fresh
patterns:
  - ../../midi/straight_eighths.mid
  - ../../midi/waltz_3_4.mid
  - ../../midi/triplets.mid
  - ../../midi/syncopated.mid
  - ../../midi/accented.mid
seeds: {from: 100, count: 10}
episodes: 200
steps: 25
evaluate: {takes: 10}
# Common to every setting: no take dataset (a run's takes are replayed exactly from its
# seed), the simulator's realism on, exploration that covers the action space.
# The onset detector is pinned to the model the experiment was registered and run with
# (shipped:1, recipe 1, feature version 1): the default detector changed after it ran
# (docs/onsets.md), and a run's rewards come from its detector.
set:
  - train.record=false
  - onsets.model=shipped:1
  - sim.jitter=0.002
  - sim.param_noise=0.02
  - agent.warmup_steps=25
  - agent.start_offset=0.9
# `intrinsic` is the setting's train.intrinsic: false where the table says
# train.intrinsic=false, true for every setting with an intrinsic reward.
settings:
  ext: {intrinsic: false, set: [train.intrinsic=false]}
  progress: {intrinsic: true, set: [curiosity.kind=progress, curiosity.beta=1]}
  literal: {intrinsic: true, set: [curiosity.kind=progress_literal, curiosity.beta=1]}
  mean: {intrinsic: true, set: [curiosity.kind=progress_mean, curiosity.beta=1]}
  iac: {intrinsic: true, set: [curiosity.kind=iac, curiosity.window=10, curiosity.beta=1]}
  surprise: {intrinsic: true, set: [curiosity.kind=surprise, curiosity.beta=1]}
  paper-ext: {intrinsic: false, set: [reward.kind=paper, train.intrinsic=false]}
  paper-progress: {intrinsic: true, set: [reward.kind=paper, curiosity.kind=progress, curiosity.beta=1],
                   baseline: paper-ext}
  norm-0.1: {intrinsic: true, set: [curiosity.normalize=true, curiosity.beta=0.1]}
  norm-1: {intrinsic: true, set: [curiosity.normalize=true, curiosity.beta=1]}
  merged-ext: {intrinsic: false, set: ["agent.critic_merged_hidden=[20]", train.intrinsic=false]}
  merged-progress: {intrinsic: true, set: ["agent.critic_merged_hidden=[20]", curiosity.kind=progress,
                                           curiosity.beta=1], baseline: merged-ext}

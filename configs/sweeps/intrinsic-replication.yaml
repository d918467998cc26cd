# A pre-registered replication (docs/experiments.md, "Replication with the detector of
# 2026-12-24"): the two settings that reproduced the claim on the fresh seeds 100-109 and
# their baseline, again on the seeds 200-209, which no run has used, with the onset detector
# that is the default since 2026-12-24 (shipped:3, recipe 10 with feature version 4) instead
# of the one the experiment was run with (shipped:1). Nothing else differs from
# configs/sweeps/intrinsic-fresh.yaml.
#   zrob sweep configs/sweeps/intrinsic-replication.yaml --out results/intrinsic-replication
#   zrob sweep --report results/intrinsic-replication --readme docs/experiments.md
# (from the repository root). 5 patterns x 3 settings x 10 seeds = 150 runs of N = 200, T = 25.
# Pattern paths are relative to this file.
name: intrinsic-replication
patterns:
  - ../../midi/straight_eighths.mid
  - ../../midi/waltz_3_4.mid
  - ../../midi/triplets.mid
  - ../../midi/syncopated.mid
  - ../../midi/accented.mid
seeds: {from: 200, count: 10}
episodes: 200
steps: 25
evaluate: {takes: 10}
set:
  - train.record=false
  - onsets.model=shipped:3
  - sim.jitter=0.002
  - sim.param_noise=0.02
  - agent.warmup_steps=25
  - agent.start_offset=0.9
settings:
  ext: {intrinsic: false, set: [train.intrinsic=false]}
  surprise: {intrinsic: true, set: [curiosity.kind=surprise, curiosity.beta=1]}
  norm-1: {intrinsic: true, set: [curiosity.normalize=true, curiosity.beta=1]}

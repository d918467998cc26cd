# The paper's experiment in simulation: five patterns, the extrinsic reward alone and
# with the intrinsic one, three seeds, N = 200 episodes of T = 25 steps.
#   zrob sweep configs/sweeps/paper.yaml              (from the repository root)
#   python benchmarks/reproduce_paper.py              (the same, plus the README table)
# Pattern paths are relative to this file.
name: paper
patterns:
  - ../../midi/straight_eighths.mid
  - ../../midi/waltz_3_4.mid
  - ../../midi/triplets.mid
  - ../../midi/syncopated.mid
  - ../../midi/accented.mid
seeds: {from: 0, count: 3}
episodes: 200
steps: 25
settings:
  ext: {intrinsic: false}
  int: {intrinsic: true}
evaluate: {takes: 10}
# Hundreds of simulated runs: the takes are not kept as a dataset (each run's FLACs would
# take about 200 MB); the simulated rig with a run's seed plays them again exactly.
set: ["train.record=false"]

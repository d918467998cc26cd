# zrob identify, 2026-12-21 16:44 UTC: the simulator fitted to 60 recorded takes of /work/main/results/bench-sim2real/identify/standin-9/takes
# (rig standin); CMA-ES, best of 2 restarts, cost 5.72 per take, 100 % of the onsets matched, timing RMS 1.80 ms.
# Only the fitted keys: load it over the rig's config, e.g. --config fitted.yaml
arms:
  - name: right
    gain: 0.746626  # fitted +- 0.0216 (SD over 2 restarts); the run's config had 1
    physics:
      k: 9.95062  # fitted +- 2.95 N*m/rad (SD over 2 restarts); the run's config had 10
      c: 0.0494126  # fitted +- 0.0105 N*m*s/rad (SD over 2 restarts); the run's config had 0.04
      phi_rest: -0.139635  # fitted +- 0.022 rad (SD over 2 restarts); the run's config had -0.2
  - name: left
    gain: 0.773074  # fitted +- 0.00691 (SD over 2 restarts); the run's config had 1
    physics:
      k: 2.28731  # fitted +- 0.0231 N*m/rad (SD over 2 restarts); the run's config had 3
      c: 0.00289188  # fitted +- 2.45e-05 N*m*s/rad (SD over 2 restarts); the run's config had 0.0033
      phi_rest: -0.107072  # fitted +- 0.0599 rad (SD over 2 restarts); the run's config had -0.2
drum:
  height: -0.124145  # fitted +- 0.0189 m (SD over 2 restarts); the run's config had -0.118
  k_c: 426210  # fitted +- 1.33e+06 N/m^n (SD over 2 restarts); the run's config had 300000
acoustics:
  latency: 0.00705634  # fitted +- 0.000459 s (SD over 2 restarts); the run's config had 0.004
audio:
  latency: 0.00705634  # the simulated rig aligns its takes with its own acoustic latency (= acoustics.latency above)

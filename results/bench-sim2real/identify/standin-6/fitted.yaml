# zrob identify, 2026-12-21 16:32 UTC: the simulator fitted to 60 recorded takes of /work/main/results/bench-sim2real/identify/standin-6/takes
# (rig standin); CMA-ES, best of 2 restarts, cost 15.7 per take, 99 % of the onsets matched, timing RMS 1.90 ms.
# Only the fitted keys: load it over the rig's config, e.g. --config fitted.yaml
arms:
  - name: right
    gain: 1.03898  # fitted +- 0.0338 (SD over 2 restarts); the run's config had 1
    physics:
      k: 8.71399  # fitted +- 0.681 N*m/rad (SD over 2 restarts); the run's config had 10
      c: 0.0398157  # fitted +- 0.0103 N*m*s/rad (SD over 2 restarts); the run's config had 0.04
      phi_rest: -0.269053  # fitted +- 0.0507 rad (SD over 2 restarts); the run's config had -0.2
  - name: left
    gain: 1.50111  # fitted +- 0.00533 (SD over 2 restarts); the run's config had 1
    physics:
      k: 3.95423  # fitted +- 0.031 N*m/rad (SD over 2 restarts); the run's config had 3
      c: 0.00334554  # fitted +- 0.00162 N*m*s/rad (SD over 2 restarts); the run's config had 0.0033
      phi_rest: -0.170012  # fitted +- 0.0427 rad (SD over 2 restarts); the run's config had -0.2
drum:
  height: -0.109714  # fitted +- 0.017 m (SD over 2 restarts); the run's config had -0.118
  k_c: 324350  # fitted +- 3.28e+04 N/m^n (SD over 2 restarts); the run's config had 300000
acoustics:
  latency: 0.00216171  # fitted +- 0.00102 s (SD over 2 restarts); the run's config had 0.004
audio:
  latency: 0.00216171  # the simulated rig aligns its takes with its own acoustic latency (= acoustics.latency above)

# zrob identify, 2026-12-21 16:24 UTC: the simulator fitted to 60 recorded takes of /work/main/results/bench-sim2real/identify/standin-3/takes
# (rig standin); CMA-ES, best of 2 restarts, cost 21.1 per take, 100 % of the onsets matched, timing RMS 2.36 ms.
# Only the fitted keys: load it over the rig's config, e.g. --config fitted.yaml
arms:
  - name: right
    gain: 1.0842  # fitted +- 0.0441 (SD over 2 restarts); the run's config had 1
    physics:
      k: 13.0136  # fitted +- 0.985 N*m/rad (SD over 2 restarts); the run's config had 10
      c: 0.0564209  # fitted +- 0.02 N*m*s/rad (SD over 2 restarts); the run's config had 0.04
      phi_rest: -0.087138  # fitted +- 0.00741 rad (SD over 2 restarts); the run's config had -0.2
  - name: left
    gain: 0.851735  # fitted +- 0.00332 (SD over 2 restarts); the run's config had 1
    physics:
      k: 2.84171  # fitted +- 0.00279 N*m/rad (SD over 2 restarts); the run's config had 3
      c: 0.006525  # fitted +- 0.000367 N*m*s/rad (SD over 2 restarts); the run's config had 0.0033
      phi_rest: -0.107958  # fitted +- 0.0203 rad (SD over 2 restarts); the run's config had -0.2
drum:
  height: -0.108163  # fitted +- 0.00178 m (SD over 2 restarts); the run's config had -0.118
  k_c: 471879  # fitted +- 1.91e+05 N/m^n (SD over 2 restarts); the run's config had 300000
acoustics:
  latency: 0.0028908  # fitted +- 0.000112 s (SD over 2 restarts); the run's config had 0.004
audio:
  latency: 0.0028908  # the simulated rig aligns its takes with its own acoustic latency (= acoustics.latency above)

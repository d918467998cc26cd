# zrob identify, 2026-12-21 16:38 UTC: the simulator fitted to 60 recorded takes of /work/main/results/bench-sim2real/identify/standin-8/takes
# (rig standin); CMA-ES, best of 2 restarts, cost 27.3 per take, 100 % of the onsets matched, timing RMS 2.57 ms.
# Only the fitted keys: load it over the rig's config, e.g. --config fitted.yaml
arms:
  - name: right
    gain: 0.789531  # fitted +- 0.0606 (SD over 2 restarts); the run's config had 1
    physics:
      k: 8.94153  # fitted +- 0.0232 N*m/rad (SD over 2 restarts); the run's config had 10
      c: 0.0147466  # fitted +- 0.0187 N*m*s/rad (SD over 2 restarts); the run's config had 0.04
      phi_rest: -0.300074  # fitted +- 0.0891 rad (SD over 2 restarts); the run's config had -0.2
  - name: left
    gain: 1.26811  # fitted +- 0.0209 (SD over 2 restarts); the run's config had 1
    physics:
      k: 4.01216  # fitted +- 0.0407 N*m/rad (SD over 2 restarts); the run's config had 3
      c: 0.00413393  # fitted +- 0.00112 N*m*s/rad (SD over 2 restarts); the run's config had 0.0033
      phi_rest: -0.210941  # fitted +- 0.0154 rad (SD over 2 restarts); the run's config had -0.2
drum:
  height: -0.13341  # fitted +- 0.0042 m (SD over 2 restarts); the run's config had -0.118
  k_c: 83243.5  # fitted +- 7.56e+05 N/m^n (SD over 2 restarts); the run's config had 300000
acoustics:
  latency: 0.00522121  # fitted +- 0.00144 s (SD over 2 restarts); the run's config had 0.004
audio:
  latency: 0.00522121  # the simulated rig aligns its takes with its own acoustic latency (= acoustics.latency above)

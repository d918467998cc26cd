# zrob identify, 2026-12-21 16:38 UTC: the simulator fitted to 60 recorded takes of /work/main/results/bench-sim2real/identify/standin-7/takes
# (rig standin); CMA-ES, best of 2 restarts, cost 18.1 per take, 100 % of the onsets matched, timing RMS 2.55 ms.
# Only the fitted keys: load it over the rig's config, e.g. --config fitted.yaml
arms:
  - name: right
    gain: 1.26317  # fitted +- 0.0174 (SD over 2 restarts); the run's config had 1
    physics:
      k: 8.95713  # fitted +- 0.318 N*m/rad (SD over 2 restarts); the run's config had 10
      c: 0.0282547  # fitted +- 0.00139 N*m*s/rad (SD over 2 restarts); the run's config had 0.04
      phi_rest: -0.217926  # fitted +- 0.0187 rad (SD over 2 restarts); the run's config had -0.2
  - name: left
    gain: 1.58159  # fitted +- 0.00419 (SD over 2 restarts); the run's config had 1
    physics:
      k: 3.30962  # fitted +- 0.0371 N*m/rad (SD over 2 restarts); the run's config had 3
      c: 0.00253055  # fitted +- 0.000332 N*m*s/rad (SD over 2 restarts); the run's config had 0.0033
      phi_rest: -0.0494861  # fitted +- 0.0202 rad (SD over 2 restarts); the run's config had -0.2
drum:
  height: -0.102623  # fitted +- 0.00242 m (SD over 2 restarts); the run's config had -0.118
  k_c: 287178  # fitted +- 4.06e+04 N/m^n (SD over 2 restarts); the run's config had 300000
acoustics:
  latency: 0.00263766  # fitted +- 0.000137 s (SD over 2 restarts); the run's config had 0.004
audio:
  latency: 0.00263766  # the simulated rig aligns its takes with its own acoustic latency (= acoustics.latency above)

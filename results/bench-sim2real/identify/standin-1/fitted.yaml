# zrob identify, 2026-12-21 16:17 UTC: the simulator fitted to 60 recorded takes of /work/main/results/bench-sim2real/identify/standin-1/takes
# (rig standin); CMA-ES, best of 2 restarts, cost 33 per take, 99 % of the onsets matched, timing RMS 2.90 ms.
# Only the fitted keys: load it over the rig's config, e.g. --config fitted.yaml
arms:
  - name: right
    gain: 1.49654  # fitted +- 0.0482 (SD over 2 restarts); the run's config had 1
    physics:
      k: 9.55701  # fitted +- 0.955 N*m/rad (SD over 2 restarts); the run's config had 10
      c: 0.040591  # fitted +- 0.00655 N*m*s/rad (SD over 2 restarts); the run's config had 0.04
      phi_rest: -0.319478  # fitted +- 0.0533 rad (SD over 2 restarts); the run's config had -0.2
  - name: left
    gain: 0.933514  # fitted +- 0.00831 (SD over 2 restarts); the run's config had 1
    physics:
      k: 3.39778  # fitted +- 0.0188 N*m/rad (SD over 2 restarts); the run's config had 3
      c: 0.00400755  # fitted +- 0.000128 N*m*s/rad (SD over 2 restarts); the run's config had 0.0033
      phi_rest: -0.190062  # fitted +- 0.0424 rad (SD over 2 restarts); the run's config had -0.2
drum:
  height: -0.100397  # fitted +- 0.0116 m (SD over 2 restarts); the run's config had -0.118
  k_c: 1.28135e+06  # fitted +- 7.22e+04 N/m^n (SD over 2 restarts); the run's config had 300000
acoustics:
  latency: 0.00921676  # fitted +- 0.000325 s (SD over 2 restarts); the run's config had 0.004
audio:
  latency: 0.00921676  # the simulated rig aligns its takes with its own acoustic latency (= acoustics.latency above)

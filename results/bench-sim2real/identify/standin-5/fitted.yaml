# zrob identify, 2026-12-21 16:32 UTC: the simulator fitted to 60 recorded takes of /work/main/results/bench-sim2real/identify/standin-5/takes
# (rig standin); CMA-ES, best of 2 restarts, cost 8.92 per take, 100 % of the onsets matched, timing RMS 2.02 ms.
# Only the fitted keys: load it over the rig's config, e.g. --config fitted.yaml
arms:
  - name: right
    gain: 0.798371  # fitted +- 0.021 (SD over 2 restarts); the run's config had 1
    physics:
      k: 7.18045  # fitted +- 0.282 N*m/rad (SD over 2 restarts); the run's config had 10
      c: 0.0352204  # fitted +- 0.00541 N*m*s/rad (SD over 2 restarts); the run's config had 0.04
      phi_rest: -0.303341  # fitted +- 0.00351 rad (SD over 2 restarts); the run's config had -0.2
  - name: left
    gain: 0.93331  # fitted +- 0.0104 (SD over 2 restarts); the run's config had 1
    physics:
      k: 3.52443  # fitted +- 0.108 N*m/rad (SD over 2 restarts); the run's config had 3
      c: 0.00316763  # fitted +- 0.00162 N*m*s/rad (SD over 2 restarts); the run's config had 0.0033
      phi_rest: -0.226847  # fitted +- 0.0396 rad (SD over 2 restarts); the run's config had -0.2
drum:
  height: -0.120165  # fitted +- 2.86e-05 m (SD over 2 restarts); the run's config had -0.118
  k_c: 1.19594e+06  # fitted +- 7.34e+05 N/m^n (SD over 2 restarts); the run's config had 300000
acoustics:
  latency: 0.00417359  # fitted +- 6.36e-05 s (SD over 2 restarts); the run's config had 0.004
audio:
  latency: 0.00417359  # the simulated rig aligns its takes with its own acoustic latency (= acoustics.latency above)

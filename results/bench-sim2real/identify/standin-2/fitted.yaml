# zrob identify, 2026-12-21 16:17 UTC: the simulator fitted to 60 recorded takes of /work/main/results/bench-sim2real/identify/standin-2/takes
# (rig standin); CMA-ES, best of 2 restarts, cost 14.2 per take, 99 % of the onsets matched, timing RMS 1.75 ms.
# Only the fitted keys: load it over the rig's config, e.g. --config fitted.yaml
arms:
  - name: right
    gain: 1.64045  # fitted +- 0.147 (SD over 2 restarts); the run's config had 1
    physics:
      k: 7.02742  # fitted +- 3.32 N*m/rad (SD over 2 restarts); the run's config had 10
      c: 0.0522505  # fitted +- 0.00505 N*m*s/rad (SD over 2 restarts); the run's config had 0.04
      phi_rest: -0.135578  # fitted +- 0.0321 rad (SD over 2 restarts); the run's config had -0.2
  - name: left
    gain: 0.744805  # fitted +- 0.00553 (SD over 2 restarts); the run's config had 1
    physics:
      k: 3.70638  # fitted +- 0.0433 N*m/rad (SD over 2 restarts); the run's config had 3
      c: 0.00234427  # fitted +- 1.43e-05 N*m*s/rad (SD over 2 restarts); the run's config had 0.0033
      phi_rest: -0.2295  # fitted +- 0.0287 rad (SD over 2 restarts); the run's config had -0.2
drum:
  height: -0.105343  # fitted +- 0.0106 m (SD over 2 restarts); the run's config had -0.118
  k_c: 123698  # fitted +- 4e+05 N/m^n (SD over 2 restarts); the run's config had 300000
acoustics:
  latency: 0.00187251  # fitted +- 8.23e-05 s (SD over 2 restarts); the run's config had 0.004
audio:
  latency: 0.00187251  # the simulated rig aligns its takes with its own acoustic latency (= acoustics.latency above)

# zrob identify, 2026-12-21 16:24 UTC: the simulator fitted to 60 recorded takes of /work/main/results/bench-sim2real/identify/standin-4/takes
# (rig standin); CMA-ES, best of 2 restarts, cost 20.1 per take, 99 % of the onsets matched, timing RMS 2.08 ms.
# Only the fitted keys: load it over the rig's config, e.g. --config fitted.yaml
arms:
  - name: right
    gain: 0.850088  # fitted +- 0.00235 (SD over 2 restarts); the run's config had 1
    physics:
      k: 7.42918  # fitted +- 0.901 N*m/rad (SD over 2 restarts); the run's config had 10
      c: 0.0401776  # fitted +- 0.00776 N*m*s/rad (SD over 2 restarts); the run's config had 0.04
      phi_rest: -0.112  # fitted +- 0.0624 rad (SD over 2 restarts); the run's config had -0.2
  - name: left
    gain: 0.918775  # fitted +- 0.0258 (SD over 2 restarts); the run's config had 1
    physics:
      k: 3.73578  # fitted +- 0.186 N*m/rad (SD over 2 restarts); the run's config had 3
      c: 0.00462238  # fitted +- 0.00244 N*m*s/rad (SD over 2 restarts); the run's config had 0.0033
      phi_rest: -0.184565  # fitted +- 0.0129 rad (SD over 2 restarts); the run's config had -0.2
drum:
  height: -0.110443  # fitted +- 0.00358 m (SD over 2 restarts); the run's config had -0.118
  k_c: 414676  # fitted +- 4.34e+05 N/m^n (SD over 2 restarts); the run's config had 300000
acoustics:
  latency: 0.0029109  # fitted +- 0.000313 s (SD over 2 restarts); the run's config had 0.004
audio:
  latency: 0.0029109  # the simulated rig aligns its takes with its own acoustic latency (= acoustics.latency above)

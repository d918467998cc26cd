# zrob identify, 2026-12-21 16:45 UTC: the simulator fitted to 60 recorded takes of /work/main/results/bench-sim2real/identify/standin-10/takes
# (rig standin); CMA-ES, best of 2 restarts, cost 17 per take, 100 % of the onsets matched, timing RMS 2.52 ms.
# Only the fitted keys: load it over the rig's config, e.g. --config fitted.yaml
arms:
  - name: right
    gain: 0.968976  # fitted +- 0.0409 (SD over 2 restarts); the run's config had 1
    physics:
      k: 10.0109  # fitted +- 0.637 N*m/rad (SD over 2 restarts); the run's config had 10
      c: 0.0214525  # fitted +- 0.0157 N*m*s/rad (SD over 2 restarts); the run's config had 0.04
      phi_rest: -0.251949  # fitted +- 0.0493 rad (SD over 2 restarts); the run's config had -0.2
  - name: left
    gain: 1.15902  # fitted +- 0.00663 (SD over 2 restarts); the run's config had 1
    physics:
      k: 2.36502  # fitted +- 0.0224 N*m/rad (SD over 2 restarts); the run's config had 3
      c: 0.00418389  # fitted +- 0.000177 N*m*s/rad (SD over 2 restarts); the run's config had 0.0033
      phi_rest: -0.254372  # fitted +- 0.0226 rad (SD over 2 restarts); the run's config had -0.2
drum:
  height: -0.110099  # fitted +- 0.00693 m (SD over 2 restarts); the run's config had -0.118
  k_c: 209932  # fitted +- 1.23e+05 N/m^n (SD over 2 restarts); the run's config had 300000
acoustics:
  latency: 0.00765557  # fitted +- 4.57e-05 s (SD over 2 restarts); the run's config had 0.004
audio:
  latency: 0.00765557  # the simulated rig aligns its takes with its own acoustic latency (= acoustics.latency above)

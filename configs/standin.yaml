# A stand-in for real arms (docs/sim2real.md): the simulated pair with hidden springs,
# damping, rest angles, drum head, latency and per-arm loudness drawn from standin.seed,
# timing jitter and per-take parameter noise on, and a recorded snare as the drum.
#   zrob train --config configs/standin.yaml --midi midi/triplets.mid
#   zrob calibrate --identify --config configs/standin.yaml --out fitted.yaml
rig: standin
standin:
  seed: 1          # another seed is another rig
  spread: 1.0      # 1 = the documented ranges of zrob_imrl.sim.standin.RANGES
  sound: /usr/share/hydrogen/data/drumkits/ColomboAcousticDrumkit/snare-opaque-normal-mic-normal_shot2.flac
sim:
  jitter: 0.001    # s, SD of each stroke's timing error (host, bus, motor)
  param_noise: 0.02  # relative SD of k, c and the rest angle from take to take

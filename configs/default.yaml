# zrob-imrl default config: the simulated pair of ZRob arms and the paper's defaults
# (N = 200 episodes of T = 25 steps, Table 2 hyperparameters, section 4.1 networks).
# Units are SI (s, Hz, rad, N*m).  Angles may be written as 'pi/8'.
# A file given with --config needs only the keys it changes; --set key=value goes on top.
# Arms: entries that name existing arms change them and keep the others; naming a new
# arm replaces the whole list.
# Written by scripts/write_default_config.py from src/zrob_imrl/config.py.

rig: sim  # sim | can | serial
seed: 0
pattern:  # How a MIDI file becomes a pattern for the arms (see ``docs/midi.md``).
  window: 1.5  # longest pattern accepted; also the take length [s]
  channels: [10]  # MIDI channels played (1-16; GM drums are 10)
  note_map: {38: right, 40: left}  # note number -> arm
  unmapped: alternate  # notes not in note_map: alternate | ignore | error | an arm name
  merge: 0.001  # notes of one arm closer than this are one stroke [s]

arms:  # One arm: its name, its exploration range (paper Fig. 10) and its vertical shift.
  - name: right
    f_range: [5.0, 11.0]  # stroke frequency explored [Hz]
    A_range: [0.39269908169872414, 0.7853981633974483]  # stroke amplitude explored [rad]
    B: 0.2617993877991494  # vertical shift of every stroke (Table 1) [rad]
  - name: left
    f_range: [5.0, 11.0]  # stroke frequency explored [Hz]
    A_range: [0.39269908169872414, 0.7853981633974483]  # stroke amplitude explored [rad]
    B: 0.2617993877991494  # vertical shift of every stroke (Table 1) [rad]

sim:  # The built-in simulated rig.
  dt: 2.0e-05  # integrator time step [s]
  settle: 0.3  # rest before the first stroke [s]
  tail: 0.25  # recorded after the pattern ends [s]
  jitter: 0.0  # SD of random timing error per stroke (realism) [s]
  param_noise: 0.0  # relative SD of per-take physical parameter noise

audio:  # Recording and onset detection.
  sr: 44100  # sample rate [Hz]
  channels: 1  # input channels
  device: ''  # input device name or index; empty = default
  pre_roll: 0.3  # recorded before the plan starts [s]
  bin: 0.02  # onset feature vector bin width [s]

reward:  # Extrinsic reward (see ``docs/reward.md``).
  kind: matched  # matched | paper (Eq. 6)
  window: 0.05  # largest onset-to-note distance that matches [s]
  velocity_weight: 0.1  # weight of loudness departing from MIDI velocity

agent:  # DDPG (paper section 4.1 and Table 2).
  actor_lr: 0.001  # Table 2
  critic_lr: 0.002  # Table 2
  tau: 0.005  # soft target update, Table 2
  gamma: 0.99  # discount, Table 2
  sigma: 0.05  # exploration noise scale, Table 2
  ou_theta: 0.15  # Ornstein-Uhlenbeck mean reversion
  noise: ou  # ou | gaussian | none
  actor_hidden: [150, 100]  # actor layers, section 4.1
  critic_state_hidden: [20, 20]  # critic state path, section 4.1
  critic_action_hidden: [20]  # critic action path, section 4.1
  batch_size: 64
  buffer_size: 100000
  warmup_steps: 0  # random actions before the policy acts [steps]
  gradient_steps: 1  # updates per environment step

curiosity:  # Internal model and intrinsic reward (Algorithm 2).
  kind: progress  # progress (Algorithm 2) | surprise | none
  lr: 0.0001  # internal model learning rate, Table 2
  beta: 1.0  # weight of the intrinsic reward
  normalize: false

train:  # Algorithm 1.
  episodes: 200  # N
  steps: 25  # T
  intrinsic: false
  runs_dir: runs

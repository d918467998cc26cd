# zrob-imrl default config: the simulated pair of ZRob arms and the paper's defaults
# (N = 200 episodes of T = 25 steps, Table 2 hyperparameters, section 4.1 networks).
# Units are SI (s, Hz, rad, N*m).  Angles may be written as 'pi/8'.
# A file given with --config needs only the keys it changes; --set key=value goes on top.
# Arms: entries that name existing arms change them and keep the others; naming a new
# arm replaces the whole list.
# Written by scripts/write_default_config.py from src/zrob_imrl/config.py.

rig: sim  # sim | can | serial | standin
seed: 0
pattern:  # How a MIDI file becomes a pattern for the arms (see ``docs/midi.md``).
  window: 1.5  # longest pattern accepted; also the take length [s]
  channels: [10]  # MIDI channels played (1-16; GM drums are 10)
  note_map: {38: right, 40: left}  # note number -> arm
  unmapped: alternate  # notes not in note_map: alternate | ignore | error | an arm name
  merge: 0.001  # notes of one arm closer than this are one stroke [s]
  strict: false  # notes of one arm closer than it can strike (1 / its f_range high): false = a warning, true = an error (docs/midi.md)

arms:  # One arm: its name, its exploration range (paper Fig. 10) and its vertical shift.
  - name: right
    f_range: [5.0, 11.0]  # stroke frequency explored [Hz]
    A_range: [0.39269908169872414, 0.7853981633974483]  # stroke amplitude explored [rad]
    B: 0.2617993877991494  # vertical shift of every stroke (Table 1) [rad]
    gain: 1.0  # loudness of this arm's hits at the microphone relative to acoustics.gain (zrob identify fits it)
    physics:  # Mechanics of one ZRob arm holding a 40 cm hickory stick (``docs/contact.md``).
      L1: 0.15  # motor axis to gripper pivot [m]
      L2: 0.3  # gripper pivot to stick tip [m]
      r2: 0.08  # gripper pivot to the stick's centre of mass [m]
      m: 0.05  # stick mass [kg]
      I: 0.0007  # stick (and moving jaw) inertia about its centre of mass [kg*m^2]
      k: 10.0  # gripper spring stiffness [N*m/rad]
      phi_rest: -0.2  # spring rest angle of the stick to the link (+ = tip up) [rad]
      c: 0.04  # gripper joint damping [N*m*s/rad]
      phi_min: -0.9  # lower hard stop of the gripper [rad]
      phi_max: 0.9  # upper hard stop of the gripper [rad]
      stop_k: 60.0  # stiffness of the rubber hard stops [N*m/rad^1.5]
      stop_c: 0.5  # Hunt-Crossley damping of the hard stops [s/rad]
      tracking_tau: 0.003  # motor tracking time constant (0 = exact) [s]
      max_speed: 40.0  # motor speed limit [rad/s]
      max_accel: 1500.0  # motor acceleration limit (peak torque / arm inertia) [rad/s^2]
  - name: left
    f_range: [5.0, 11.0]  # stroke frequency explored [Hz]
    A_range: [0.39269908169872414, 0.7853981633974483]  # stroke amplitude explored [rad]
    B: 0.2617993877991494  # vertical shift of every stroke (Table 1) [rad]
    gain: 1.0  # loudness of this arm's hits at the microphone relative to acoustics.gain (zrob identify fits it)
    physics:  # Mechanics of one ZRob arm holding a 40 cm hickory stick (``docs/contact.md``).
      L1: 0.15  # motor axis to gripper pivot [m]
      L2: 0.3  # gripper pivot to stick tip [m]
      r2: 0.08  # gripper pivot to the stick's centre of mass [m]
      m: 0.05  # stick mass [kg]
      I: 0.0007  # stick (and moving jaw) inertia about its centre of mass [kg*m^2]
      k: 3.0  # gripper spring stiffness [N*m/rad]
      phi_rest: -0.2  # spring rest angle of the stick to the link (+ = tip up) [rad]
      c: 0.0033  # gripper joint damping [N*m*s/rad]
      phi_min: -0.9  # lower hard stop of the gripper [rad]
      phi_max: 0.9  # upper hard stop of the gripper [rad]
      stop_k: 60.0  # stiffness of the rubber hard stops [N*m/rad^1.5]
      stop_c: 0.5  # Hunt-Crossley damping of the hard stops [s/rad]
      tracking_tau: 0.003  # motor tracking time constant (0 = exact) [s]
      max_speed: 40.0  # motor speed limit [rad/s]
      max_accel: 1500.0  # motor acceleration limit (peak torque / arm inertia) [rad/s^2]

sim:  # The built-in simulated rig: integrator settings and realism switches.
  dt: 0.001  # RK4 step in free flight [s]
  dt_contact: 0.0001  # RK4 step near and in contact [s]
  contact_margin: 0.001  # tip gap below which the fine step is used [m]
  settle: 0.1  # rest before the first stroke [s]
  tail: 0.1  # simulated after the last stroke ends [s]
  min_hit_velocity: 0.05  # slower contacts are not hits [m/s]
  jitter: 0.0  # SD of random timing error per stroke (realism) [s]
  param_noise: 0.0  # relative SD of per-take physical parameter noise (realism)

drum:  # The snare's batter head: a horizontal plane below the motor axis (``docs/contact.md``).
  height: -0.118  # membrane height relative to the motor axis [m]
  x_min: 0.25  # near edge of the head under the stick tip [m]
  x_max: 0.6  # far edge of the head [m]
  k_c: 300000.0  # Hunt-Crossley contact stiffness [N/m^n]
  n: 1.5  # contact force exponent
  c_h: 0.05  # Hunt-Crossley damping [s/m]

acoustics:  # What the simulated microphone hears (``zrob_imrl.sim.acoustics``; amplitudes in full scale).
  latency: 0.004  # stick contact to onset in the recording [s]
  gain: 0.25  # peak amplitude of a hit at v_ref
  v_ref: 10.0  # reference impact speed [m/s]
  exponent: 0.8  # loudness law: amplitude ~ v ** exponent
  head_freq: 210.0  # batter head fundamental [Hz]
  head_decay: 0.05  # head tone decay time constant [s]
  snare_decay: 0.03  # snare-wire noise decay time constant [s]
  snare_band: [1500.0, 9000.0]  # snare noise pass band [Hz]
  click_decay: 0.0004  # stick click decay time constant [s]
  length: 0.3  # length of one hit template [s]
  variants: 4  # distinct noise bursts the hits cycle through
  noise_level: 0.002  # RMS of the background white noise
  hum_level: 0.004  # peak amplitude of the motor hum's fundamental
  hum_freq: 150.0  # hum fundamental [Hz]
  hum_harmonics: 5  # hum harmonics (amplitude 1/k for the k-th)

audio:  # Recording and onset detection.
  sr: 44100  # sample rate [Hz]
  channels: 1  # input channels
  device: ''  # input device name or index; empty = default
  pre_roll: 0.3  # recorded before pattern time 0 [s]
  latency: 0.004  # calibrated delay from a hit to its onset in the audio, removed when aligning takes [s]
  bin: 0.02  # onset feature vector bin width [s]

onsets:  # Onset detection tuned for robot drumming (see ``docs/onsets.md``).
  method: learned  # learned: the onset model picks the envelope peaks that are strokes; rules: the thresholds below do (docs/onsets.md)
  candidate_threshold: 0.4  # learned: envelope peaks the model looks at [dB]
  min_prob: null  # learned: probability a peak belongs to a stroke that keeps it; empty = the onset model's own (0.5 for models that record none; docs/onsets.md)
  screen: true  # learned: the model judges only the peaks that pass min_snr (the rest are dropped either way); false: the model judges every peak, as before the screen (the same onsets but for a rounding at min_prob, docs/performance.md)
  model: ''  # learned: onset model file calibrated on this drum by zrob calibrate --onsets (relative to the config file); empty = the shipped model; shipped:1 = the one shipped until 2026-12-23 (docs/onsets.md)
  frame: 0.0232  # analysis window (rounded to a power of two in samples) [s]
  hop: 0.0029  # hop between frames [s]
  n_mels: 64  # mel bands
  fmin: 40.0  # lowest band edge [Hz]
  fmax: 16000.0  # highest band edge (capped at sr/2) [Hz]
  background: 0.15  # window of the stationary background removed from each band [s]
  lag: 2  # spectral flux lag [frames]
  top: 0.5  # fraction of bands, those rising most, averaged into the envelope
  threshold: 1.0  # rules: mean rise across bands an onset needs [dB]
  spread: 2.5  # rules: and this many robust deviations (MAD) above the envelope's median
  relative: 0.1  # rules: peak also needs this fraction of the loudest peak's strength
  min_snr: 6.0  # power an onset adds over the stationary background [dB]
  min_gap: 0.025  # closest two onsets may be [s]
  refine: true
  attack_contrast: 15.0  # rise of the waveform envelope that times an onset to the sample (else soft_lead) [dB]
  sharp_rise: 6.0  # fine flux rise that marks a sharp attack, timed on the waveform whatever its contrast [dB]
  soft_lead: 0.01  # rules: an onset not visible in the waveform starts this long before the fine flux peak [s]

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
  ou_dt: 1.0  # Ornstein-Uhlenbeck time step (needs 0 < ou_theta * ou_dt < 2)
  noise: ou  # ou | gaussian | none
  actor_hidden: [150, 100]  # actor layers, section 4.1
  critic_state_hidden: [20, 20]  # critic state path, section 4.1
  critic_action_hidden: [20]  # critic action path, section 4.1
  critic_merged_hidden: []  # layers after the two critic paths join (none: one linear layer to Q)
  batch_size: 64
  buffer_size: 100000
  warmup_steps: 0  # random actions before the policy acts [steps]
  start_offset: 0.0  # per-seed random start: the initial policy's action for s = 0 is drawn uniformly from [-x, x]^D (0: the networks' own)
  gradient_steps: 1  # updates per environment step

curiosity:  # Internal model and intrinsic reward (Algorithm 2).
  kind: progress  # progress | progress_literal | progress_mean | iac | surprise | none (docs/intrinsic.md)
  lr: 0.0001  # internal model learning rate, Table 2
  beta: 1.0  # weight of the intrinsic reward
  normalize: false
  window: 10  # iac: takes in each of the two windows whose mean errors are compared

train:  # Algorithm 1.
  episodes: 200  # N
  steps: 25  # T
  intrinsic: false
  runs_dir: runs
  record: true  # keep every take as a dataset in the run: RUN/takes (Parquet), RUN/audio (FLAC), RUN/telemetry (hardware); docs/data.md
  threads: 1  # torch CPU threads (the paper's small networks run fastest on one)

robot:  # Hardware rigs (``rig: can`` or ``rig: serial``): drivers and safety limits.
  min_angle: -0.6  # lowest arm angle any setpoint may command [rad]
  max_angle: 1.5  # highest arm angle any setpoint may command [rad]
  max_velocity: 60.0  # fastest arm velocity any setpoint may command (Table 1 peaks at 59.2) [rad/s]
  max_temperature: 70.0  # motor temperature that triggers a safe stop [degC]
  lead: 0.2  # hold the start angle this long before the plan's first move [s]
  can:  # Host-streamed MIT mode over python-can (``docs/hardware.md``).
    interface: ''  # python-can interface: socketcan | pcan | slcan | gs_usb | kvaser | virtual; empty = not configured
    channel: can0  # python-can channel (can0, PCAN_USBBUS1, /dev/ttyACM0, ...)
    bitrate: 1000000  # CAN bit rate (AK motors: 1 Mbit/s) [bit/s]
    rate: 500.0  # setpoint streaming rate per motor [Hz]
    reply_timeout: 0.05  # longest silence of a motor before a safe stop [s]
    realtime: false  # run the streaming thread with SCHED_FIFO priority when the OS allows it (off: with the GIL it stalls more than it helps, see docs/hardware.md)
    sim_motors: false  # with interface virtual: simulated AK motors answer in this process (demos)
    motors:  # One AK motor driving one arm (CAN rig); the ``*_max`` fields override the model's MIT ranges (0 = model's).
      - arm: right  # the arm this motor moves
        id: 1  # CAN id of the motor (standard 11-bit frame)
        model: AK80-6  # AK80-6 | AK60-6 | AK80-9 | AK70-10 (MIT ranges)
        direction: 1  # +1 or -1: sign of motor angle per arm angle
        zero: 0.0  # motor angle at arm angle 0 (after set-zero) [rad]
        kp: 40.0  # position gain streamed with every setpoint [N*m/rad]
        kd: 1.0  # velocity gain streamed with every setpoint [N*m*s/rad]
        p_max: 0.0  # override the model's position range (0 = model's) [rad]
        v_max: 0.0  # override the model's velocity range (0 = model's) [rad/s]
        t_max: 0.0  # override the model's torque range (0 = model's) [N*m]
        kp_max: 0.0  # override the model's kp range (0 = model's) [N*m/rad]
        kd_max: 0.0  # override the model's kd range (0 = model's) [N*m*s/rad]
      - arm: left  # the arm this motor moves
        id: 2  # CAN id of the motor (standard 11-bit frame)
        model: AK80-6  # AK80-6 | AK60-6 | AK80-9 | AK70-10 (MIT ranges)
        direction: 1  # +1 or -1: sign of motor angle per arm angle
        zero: 0.0  # motor angle at arm angle 0 (after set-zero) [rad]
        kp: 40.0  # position gain streamed with every setpoint [N*m/rad]
        kd: 1.0  # velocity gain streamed with every setpoint [N*m*s/rad]
        p_max: 0.0  # override the model's position range (0 = model's) [rad]
        v_max: 0.0  # override the model's velocity range (0 = model's) [rad/s]
        t_max: 0.0  # override the model's torque range (0 = model's) [N*m]
        kp_max: 0.0  # override the model's kp range (0 = model's) [N*m/rad]
        kd_max: 0.0  # override the model's kd range (0 = model's) [N*m*s/rad]
  serial:  # An Arduino that hosts the trajectory functions (``docs/protocol.md``).
    port: ''  # serial port (/dev/ttyACM0, COM3); empty = not configured
    baudrate: 115200  # serial speed [baud]
    ready_timeout: 4.0  # wait for the ready banner after opening (the board resets) [s]
    reply_timeout: 0.5  # wait for an ack or a status reply [s]
    heartbeat: 0.2  # host heartbeat period; the board stops the motors after 3 missed [s]
    retries: 3  # resends of a frame that got no ack or a nack

standin:  # ``rig: standin``: the simulated rig with hidden parameters, a stand-in for real arms (``docs/sim2real.md``).
  seed: 0  # draws the hidden parameters (springs, damping, rest angles, drum, latency, gains)
  spread: 1.0  # scale of the draws' ranges (1 = the documented plausible ranges, 0 = the defaults)
  sound: ''  # drum sample (WAV/FLAC) the microphone hears, or a drum's velocity layers as files separated by commas, softest first (a hit plays the layer of its speed); empty = a synthetic drum unlike the default's

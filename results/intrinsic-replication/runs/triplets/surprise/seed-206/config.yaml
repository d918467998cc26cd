rig: sim
seed: 206
pattern:
  window: 1.5
  channels:
  - 10
  note_map:
    38: right
    40: left
  unmapped: alternate
  merge: 0.001
  strict: false
arms:
- name: right
  f_range:
  - 5.0
  - 11.0
  A_range:
  - 0.39269908169872414
  - 0.7853981633974483
  B: 0.2617993877991494
  gain: 1.0
  physics:
    L1: 0.15
    L2: 0.3
    r2: 0.08
    m: 0.05
    I: 0.0007
    k: 10.0
    phi_rest: -0.2
    c: 0.04
    phi_min: -0.9
    phi_max: 0.9
    stop_k: 60.0
    stop_c: 0.5
    tracking_tau: 0.003
    max_speed: 40.0
    max_accel: 1500.0
- name: left
  f_range:
  - 5.0
  - 11.0
  A_range:
  - 0.39269908169872414
  - 0.7853981633974483
  B: 0.2617993877991494
  gain: 1.0
  physics:
    L1: 0.15
    L2: 0.3
    r2: 0.08
    m: 0.05
    I: 0.0007
    k: 3.0
    phi_rest: -0.2
    c: 0.0033
    phi_min: -0.9
    phi_max: 0.9
    stop_k: 60.0
    stop_c: 0.5
    tracking_tau: 0.003
    max_speed: 40.0
    max_accel: 1500.0
sim:
  dt: 0.001
  dt_contact: 0.0001
  contact_margin: 0.001
  settle: 0.1
  tail: 0.1
  min_hit_velocity: 0.05
  jitter: 0.002
  param_noise: 0.02
drum:
  height: -0.118
  x_min: 0.25
  x_max: 0.6
  k_c: 300000.0
  n: 1.5
  c_h: 0.05
acoustics:
  latency: 0.004
  gain: 0.25
  v_ref: 10.0
  exponent: 0.8
  head_freq: 210.0
  head_decay: 0.05
  snare_decay: 0.03
  snare_band:
  - 1500.0
  - 9000.0
  click_decay: 0.0004
  length: 0.3
  variants: 4
  noise_level: 0.002
  hum_level: 0.004
  hum_freq: 150.0
  hum_harmonics: 5
audio:
  sr: 44100
  channels: 1
  device: ''
  pre_roll: 0.3
  latency: 0.004
  bin: 0.02
onsets:
  method: learned
  candidate_threshold: 0.4
  min_prob: null
  screen: true
  model: shipped:3
  frame: 0.0232
  hop: 0.0029
  n_mels: 64
  fmin: 40.0
  fmax: 16000.0
  background: 0.15
  lag: 2
  top: 0.5
  threshold: 1.0
  spread: 2.5
  relative: 0.1
  min_snr: 6.0
  min_gap: 0.025
  refine: true
  attack_contrast: 15.0
  sharp_rise: 6.0
  soft_lead: 0.01
reward:
  kind: matched
  window: 0.05
  velocity_weight: 0.1
agent:
  actor_lr: 0.001
  critic_lr: 0.002
  tau: 0.005
  gamma: 0.99
  sigma: 0.05
  ou_theta: 0.15
  ou_dt: 1.0
  noise: ou
  actor_hidden:
  - 150
  - 100
  critic_state_hidden:
  - 20
  - 20
  critic_action_hidden:
  - 20
  critic_merged_hidden: []
  batch_size: 64
  buffer_size: 100000
  warmup_steps: 25
  start_offset: 0.9
  gradient_steps: 1
curiosity:
  kind: surprise
  lr: 0.0001
  beta: 1.0
  normalize: false
  window: 10
train:
  episodes: 200
  steps: 25
  intrinsic: true
  runs_dir: runs
  record: false
  threads: 1
robot:
  min_angle: -0.6
  max_angle: 1.5
  max_velocity: 60.0
  max_temperature: 70.0
  lead: 0.2
  can:
    interface: ''
    channel: can0
    bitrate: 1000000
    rate: 500.0
    reply_timeout: 0.05
    realtime: false
    sim_motors: false
    motors:
    - arm: right
      id: 1
      model: AK80-6
      direction: 1
      zero: 0.0
      kp: 40.0
      kd: 1.0
      p_max: 0.0
      v_max: 0.0
      t_max: 0.0
      kp_max: 0.0
      kd_max: 0.0
    - arm: left
      id: 2
      model: AK80-6
      direction: 1
      zero: 0.0
      kp: 40.0
      kd: 1.0
      p_max: 0.0
      v_max: 0.0
      t_max: 0.0
      kp_max: 0.0
      kd_max: 0.0
  serial:
    port: ''
    baudrate: 115200
    ready_timeout: 4.0
    reply_timeout: 0.5
    heartbeat: 0.2
    retries: 3
standin:
  seed: 0
  spread: 1.0
  sound: ''

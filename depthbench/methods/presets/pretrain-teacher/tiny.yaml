# Seconds: for tests only (the network learns almost nothing).
network: tiny
size: [64, 96]
data:
  worlds: 3
  frames_per_world: 2
  heldout_worlds: 2
  heldout_frames_per_world: 1
  render_size: [80, 120]
  workers: 1
loop:
  epochs: 2
  batch_size: 2
  lr: 0.001
  lr_step_epochs: 0
  log_every: 1
half: false

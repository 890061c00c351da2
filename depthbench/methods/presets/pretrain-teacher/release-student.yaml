# The release student (the stand-in for MiDaS small, the lightweight network SelfTune fine-tunes):
# the tiny network (0.22 M parameters), inverse depth, the same worlds as the teacher.
network: tiny
network_args:
  output_activation: softplus
space: inverse
size: [128, 160]
data:
  worlds: 400
  frames_per_world: 10
  heldout_worlds: 24
  heldout_frames_per_world: 4
  render_size: [160, 200]
loop:
  epochs: 7
  batch_size: 8
  lr: 0.0005
  lr_step_epochs: 5
  lr_gamma: 0.3
  log_every: 25
half: false

# The release teacher (the stand-in for the paper's large MiDaS teacher): the teacher_large
# family at CPU widths (4.1 M parameters), inverse depth, 128 x 160, 400 training worlds.
network: teacher_large
network_args:
  layers: [2, 2, 2, 2]
  widths: [32, 64, 128, 256]
  stem_width: 32
  decoder_widths: [32, 64, 96, 128]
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
  epochs: 6
  batch_size: 8
  lr: 0.0003
  lr_step_epochs: 5
  lr_gamma: 0.3
  log_every: 25

# The depth-space teacher of Table III (the stand-in for LeReS, which predicts depth, not inverse
# depth): a smaller teacher_large (1.6 M parameters) trained on depth with the same SSI loss.
network: teacher_large
network_args:
  layers: [1, 2, 2, 1]
  widths: [32, 48, 96, 192]
  stem_width: 32
  decoder_widths: [32, 48, 64, 96]
  output_activation: softplus
space: depth
size: [128, 160]
data:
  worlds: 400
  frames_per_world: 10
  heldout_worlds: 24
  heldout_frames_per_world: 4
  render_size: [160, 200]
loop:
  epochs: 5
  batch_size: 8
  lr: 0.0003
  lr_step_epochs: 4
  lr_gamma: 0.3
  log_every: 25

# Minutes on two CPU cores: 128 x 192, the same number of steps as SelfTune's cpu preset.
data:
  size: [128, 192]
  frame_step: 3
loop:
  epochs: 3
  batch_size: 4
  lr: 0.0001
  grad_clip: 5.0
  max_steps_per_epoch: 80
  log_every: 5

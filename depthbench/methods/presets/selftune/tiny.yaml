# Seconds: for tests (the numbers mean nothing).
data:
  size: [64, 96]
  max_train_frames: 8
student:
  network: tiny
  checkpoint: release:student
  args:
    output_activation: softplus
  size: [64, 96]
teacher:
  network: tiny
  checkpoint: release:student
  size: [64, 96]
norm:
  stat_frames: 4
  warmup_steps: 2
loop:
  epochs: 2
  batch_size: 2
  log_every: 1

# Seconds: for tests (the numbers mean nothing).
data:
  size: [64, 96]
  max_train_frames: 8
loop:
  epochs: 1
  batch_size: 2
  log_every: 1

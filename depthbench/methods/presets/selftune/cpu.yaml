# Minutes on two CPU cores, the same losses: a small student at 64 x 96, the teacher at 128 x 192,
# training and evaluation at 128 x 192.
data:
  size: [128, 192]
  frame_step: 3
student:
  network: tiny
  checkpoint: release:student
  args:
    output_activation: softplus
  size: [64, 96]
teacher:
  network: teacher_large
  checkpoint: release:teacher
  size: [128, 192]
norm:
  warmup_steps: 60
loop:
  epochs: 3
  batch_size: 4
  lr: 0.0002
  max_steps_per_epoch: 80
  log_every: 5

# The paper's recipe (for a GPU): 256 x 384, Adam 1e-4, batch 8, 15 epochs, the paper's weights.
data:
  size: [256, 384]
student:
  network: midas_small
  checkpoint: release:student-midas-small
  size: [256, 384]
teacher:
  network: teacher_large
  checkpoint: release:teacher
  size: [384, 576]
loss:
  w_d: 0.001
  w_sm: 0.01
  w_c: 0.01
loop:
  epochs: 15
  batch_size: 8
  lr: 0.0001
  num_workers: 4

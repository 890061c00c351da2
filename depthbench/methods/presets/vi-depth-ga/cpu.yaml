# The release teacher at 128 x 192 (no training).
data:
  size: [128, 192]

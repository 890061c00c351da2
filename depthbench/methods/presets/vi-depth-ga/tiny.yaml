# Tests: the stored size.
data:
  size: [64, 96]

stages:
  # @simulate
  # @triangulate
  # @fit_poses
  # @filter
  # @align
  # @normalise
  # @augment
  # @train
  # @evaluate

# @package _global_
# No experiment: the run is the configured scene itself.
experiment:
  name: none

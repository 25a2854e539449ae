/**:
  ros__parameters:
    damping: 0.04
    composition: recursive
    hierarchy: /tmp/other.yaml

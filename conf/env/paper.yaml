# The paper's scenario (Tables 2 and 3) with the spec's defaults.
defaults:
  - env_schema
name: paper

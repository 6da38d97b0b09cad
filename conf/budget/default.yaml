# A cell in minutes on a 2-core CPU, long enough that PODQN clearly learns.
defaults:
  - budget_schema
name: default

defaults:
  - logger_schema
name: tensorboard

defaults:
  - logger_schema
name: wandb

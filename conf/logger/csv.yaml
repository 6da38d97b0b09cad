defaults:
  - logger_schema
name: csv

"""The report: run-folder reading, statistics, tables, figures and exports (`python -m benchmarks.report`)."""

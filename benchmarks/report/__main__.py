"""`python -m benchmarks.report`: the report of a sweep folder (benchmarks.report.build)."""

from benchmarks.report.build import main

if __name__ == "__main__":
    main()

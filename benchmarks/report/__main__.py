"""`python -m benchmarks.report`: the report of a sweep folder (benchmarks.report.cli)."""

import sys

from benchmarks.report.cli import main

if __name__ == "__main__":
    # main() returns the exit status (2 on a corrupt or empty sweep): a CI step that runs
    # the report must fail when the report does.
    sys.exit(main())

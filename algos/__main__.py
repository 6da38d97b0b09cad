"""`python -m algos [all|grid|learners|q-learners|on-policy|references|non-learners|ablations|ablation-overrides]`:
registry names (or PODQN's ablation labels / overrides, SPEC §9), comma-separated, for make.

`grid` is `all` in launch order: learners from the end of the table (the recurrent ones,
the slowest cells) first, so the joblib pool's last jobs are short. (Here rather than in
`algos/registry.py`, which the package imports: running that module with `-m` would
import it twice.)
"""

import sys

from algos.podqn import ablation_labels, ablation_overrides
from algos.registry import (
    ALGORITHMS,
    LEARNERS,
    NON_LEARNERS,
    ON_POLICY,
    Q_LEARNERS,
    REFERENCES,
)

which = sys.argv[1] if len(sys.argv) > 1 else "all"
names = {
    "all": tuple(ALGORITHMS),
    "grid": (*reversed(LEARNERS), *(name for name in ALGORITHMS if name not in LEARNERS)),
    "learners": LEARNERS,
    "q-learners": Q_LEARNERS,
    "on-policy": ON_POLICY,  # the replay-buffer learners: Table 1's values, the tuning space
    "references": REFERENCES,
    "non-learners": NON_LEARNERS,
    "ablations": ablation_labels(),
    "ablation-overrides": ablation_overrides(),
}
if which not in names:
    sys.exit(f"usage: python -m algos [{'|'.join(names)}], got {which!r}")
print(",".join(names[which]))

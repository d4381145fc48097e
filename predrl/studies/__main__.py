"""`python -m predrl.studies paper|all|quick`: the paper's studies, every study, or the quick
size as Hydra overrides, on one line separated by spaces (what the Makefile reads)."""

import sys

from predrl.studies import PAPER_STUDIES, STUDIES, quick_overrides

WHAT = {"paper": PAPER_STUDIES, "all": STUDIES, "quick": quick_overrides()}

if __name__ == "__main__":
    if len(sys.argv) != 2 or sys.argv[1] not in WHAT:
        print(f"usage: python -m predrl.studies {'|'.join(WHAT)}", file=sys.stderr)
        raise SystemExit(2)
    print(" ".join(WHAT[sys.argv[1]]))

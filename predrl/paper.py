"""`python -m predrl.paper`: forwards to `predrl.studies.paper` (kept because the committed
results/paper/REPORT.md names this command)."""

from predrl.studies.paper import main

if __name__ == "__main__":
    raise SystemExit(main())

"""`python -m predrl.check`: forwards to `predrl.tools.check` (kept because README.md names
this command)."""

from predrl.tools.check import main

if __name__ == "__main__":
    raise SystemExit(main())

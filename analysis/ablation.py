"""`python -m analysis.ablation STUDY`: the command keeps its name; the ablation's verdict
table is built in analysis.paper.ablation."""

from analysis.paper.ablation import main

if __name__ == "__main__":
    raise SystemExit(main())

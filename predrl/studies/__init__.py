"""The paper's studies: the design of the paper (`baseline`), the three studies and the
sensitivity study (`paper`), the ablation of the reproduction choices (`ablation`).

The study list and the quick size are here and only here: `python -m predrl.studies` prints
them for the Makefile (`STUDIES`, `QUICK_OVERRIDES`, `PAPER_STUDIES`), and `predrl.studies.paper`
and `predrl.studies.ablation` import them. Standard library only (the schema, the run-file
contract and the analysis import the package)."""

PAPER_STUDIES = ("sampling", "step", "horizon")  # sweeps/<study>.yaml: the paper's three studies
# the paper's horizon and sampling studies with every built-in agent that runs on ENDI
# (docs/agents.md; each its own report, every agent against MPC)
AGENT_STUDIES = ("horizon-agents", "sampling-agents")
STUDIES = (*PAPER_STUDIES, *AGENT_STUDIES, "sensitivity")  # and the solver-sensitivity study
# `--quick` / `make ... QUICK=1`: every experiment at this size (runs x t_final [s])
QUICK = {"runs": 3, "t_final": 5}


def quick_overrides() -> list[str]:
    """The Hydra overrides of the quick size."""
    return [f"experiment.runs={QUICK['runs']}", f"experiment.t_final={QUICK['t_final']}"]


def quick_text() -> str:
    """'3 runs x 5 s' (help texts)."""
    return f"{QUICK['runs']} runs x {QUICK['t_final']} s"

"""The paper's studies: the design of the paper (`baseline`), the three studies and the
sensitivity study (`paper`), the ablation of the reproduction choices (`ablation`).

Standard library only (the schema, the run-file contract and the analysis import it)."""

"""The paper's claims under the name the reports cite (`analysis/claims.py`): the decision
rules live in analysis.paper, one module per claim (claim1_sweet_spot … claim7_long_horizon),
each with its rule text and thresholds beside its code."""

from analysis.paper import (
    CLAIM_TEXTS,
    CLAIMS,
    ClaimResult,
    Context,
    evaluate_claims,
    overall_verdict,
)

__all__ = ["CLAIMS", "CLAIM_TEXTS", "ClaimResult", "Context", "evaluate_claims",
           "overall_verdict"]

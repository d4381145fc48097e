"""The claims' verdict words and how verdicts combine (over agents, cells, parts, studies).

A result that the data cannot decide is `None` (an agent or cell) or UNDECIDABLE (a part). A
combination is decided only when every way of filling in the undecided results gives the same
verdict; otherwise it is UNDECIDABLE. So a claim with a part that is not applicable (or
undecidable) never holds: that part could be the one that fails.
"""

from __future__ import annotations

from itertools import product

HOLDS = "holds"
NOT_HOLD = "does not hold"
MIXED = "mixed"
NA = "not applicable"
UNDECIDABLE = "undecidable"
VERDICTS = (HOLDS, NOT_HOLD, MIXED, NA, UNDECIDABLE)
OPEN = (NA, UNDECIDABLE)


def _all_or_none(xs) -> str:
    return HOLDS if all(xs) else NOT_HOLD if not any(xs) else MIXED


def verdict_from(results) -> str:
    """Over agents or cells (True / False / None = undecidable): holds if true for all, does not
    hold if for none, mixed otherwise; UNDECIDABLE when the undecided ones could change that;
    NA when there is nothing to decide on."""
    results = list(results)
    if not results:
        return NA
    dec = [bool(r) for r in results if r is not None]
    k = len(results) - len(dec)
    outs = {_all_or_none(dec + [fill] * k) for fill in ((True, False) if k else (True,))}
    return outs.pop() if len(outs) == 1 else UNDECIDABLE


def _parts(vs) -> str:
    return HOLDS if all(v == HOLDS for v in vs) else (
        NOT_HOLD if all(v == NOT_HOLD for v in vs) else MIXED)


def combine_parts(verdicts) -> str:
    """Verdict of a claim made of parts: holds if every part holds, does not hold if every part
    does not hold, mixed otherwise; a not-applicable or undecidable part is filled in both
    ways, and the claim is UNDECIDABLE unless every filling agrees. NA if no part applies."""
    verdicts = list(verdicts)
    if not verdicts or all(v == NA for v in verdicts):
        return NA
    dec = [v for v in verdicts if v not in OPEN]
    k = len(verdicts) - len(dec)
    outs = {_parts(dec + list(f)) for f in product((HOLDS, NOT_HOLD), repeat=k)}
    return outs.pop() if len(outs) == 1 else UNDECIDABLE


def across_studies(verdicts) -> str:
    """One part decided in several studies: the studies where it applies must agree (else
    mixed); undecided studies are filled in both ways as in `combine_parts`."""
    v = [x for x in verdicts if x != NA]
    if not v:
        return NA
    return combine_parts(v)


def cells_verdict(outcomes: list[str]) -> str:
    """Cells of 'a' (A significantly better), 'b' (B significantly better), '=' (no significant
    difference), '?' (undecidable). Symmetric: holds if A wins more than half the cells and
    loses none; does not hold if A wins none; mixed otherwise (a 5 : 5 split is mixed).
    Undecidable cells are filled in every way ('a', 'b', '='); UNDECIDABLE unless all agree."""
    if not outcomes:
        return NA
    dec = [o for o in outcomes if o != "?"]
    k = len(outcomes) - len(dec)

    def rule(xs):
        w, lose = xs.count("a"), xs.count("b")
        if w > len(xs) / 2 and lose == 0:
            return HOLDS
        if w == 0:
            return NOT_HOLD
        return MIXED

    outs = {rule(dec + ["a"] * wa + ["b"] * wb + ["="] * (k - wa - wb))
            for wa in range(k + 1) for wb in range(k + 1 - wa)}
    return outs.pop() if len(outs) == 1 else UNDECIDABLE


def robustness_line(rows: list[dict]) -> str:
    """One line: is the project's verdict (rows[0]) the verdict of every alternative rule?"""
    if not rows:
        return ""
    main = rows[0]["verdict"]
    other = [r for r in rows[1:] if r["verdict"] != main]
    if not other:
        return f"robust: all {len(rows)} rules give '{main}'"
    return (f"not robust: '{main}' under the project's rule, but "
            + "; ".join(f"'{r['verdict']}' under {r['rule']}" for r in other))

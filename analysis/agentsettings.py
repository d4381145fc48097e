"""An agent's own settings count as the agent's: configs that differ only in agent settings are
one configuration of the study when no agent is in two of them.

A built-in or own agent may set hashed keys in its YAML (rql_td: agent.critic.td_n = 3; calf:
its critic settings), so its runs carry a config hash of their own although the study, the
system and the experiment are those of the other agents. Compared only within one config hash,
such an agent would be compared with nobody. Here the config hashes of a study are grouped by
their settings outside `agent.*` (the predictor's model, agent.model, stays in: model error is a
setting of the study, not of an agent); a group whose hashes hold disjoint sets of agents is
pooled under the hash of its first agent (in the analysis' agent order, MPC first), so that every
agent of the group is compared with every other. A group in which one agent appears under two
hashes is a sweep over agent settings (e.g. the ablation's variants, a sweep of
agent.critic.td_n): its hashes stay apart, each analysed on its own.

The pooled study keeps each run's own config hash in OWN_HASH (`write_summary_table` writes it
back as config_hash, recomputation rebuilds a run from it); `Study.pooled` maps each own hash to
the hash it is compared under, and `pooled_lines` names, per pooled agent, the settings in
which its config differs.
"""

from __future__ import annotations

import pandas as pd

from analysis.load import Study, agent_sort_key, flatten_config

OWN_HASH = "own_config_hash"
KEPT = ("model",)  # agent.<key> that stays in the shared settings: the study's, not the agent's


def shared_settings(plain: dict) -> dict:
    """The hashed settings of a resolved config (predrl.experiment.config.hashed_settings)
    without the agent's own: every agent.* key but those in KEPT."""
    from predrl.experiment.config import hashed_settings

    d = hashed_settings(plain)
    d["agent"] = {k: v for k, v in d.get("agent", {}).items() if k in KEPT}
    return d


def pooling(runs: pd.DataFrame, configs: dict[str, dict]) -> dict[str, str]:
    """{own config hash: the hash it is compared under} for every hash that is pooled with
    another (see the module docstring); hashes without a stored config are never pooled."""
    from predrl.experiment.config import digest

    agents = {h: set(g) for h, g in runs.groupby("config_hash")["agent"]}
    groups: dict[str, list[str]] = {}
    for h in sorted(agents):
        if isinstance(configs.get(h), dict):
            groups.setdefault(digest(shared_settings(configs[h])), []).append(h)
    out = {}
    for members in groups.values():
        every = [a for h in members for a in agents[h]]
        if len(members) < 2 or len(every) != len(set(every)):
            continue
        first = min(members, key=lambda h: min(agent_sort_key(a) for a in agents[h]))
        out.update({h: first for h in members})
    return out


def pool(study: Study) -> Study:
    """The study with its pooled config hashes (`pooling`) in config_hash and each run's own hash
    in OWN_HASH; the study itself when nothing is pooled."""
    if study.runs.empty or OWN_HASH in study.runs.columns:
        return study
    mapping = pooling(study.runs, study.configs)
    if not any(h != to for h, to in mapping.items()):
        return study
    runs = study.runs.assign(**{OWN_HASH: study.runs["config_hash"]})
    runs["config_hash"] = runs["config_hash"].map(lambda h: mapping.get(h, h))
    study.runs, study.pooled = runs, {h: to for h, to in mapping.items() if h != to}
    return study


def own_runs(runs: pd.DataFrame) -> pd.DataFrame:
    """The runs with their own config hash in config_hash (as the run files have it)."""
    if OWN_HASH not in runs.columns:
        return runs
    return runs.assign(config_hash=runs[OWN_HASH]).drop(columns=OWN_HASH)


def _agent_part(d: dict) -> dict:
    return {f"agent.{k}": v for k, v in flatten_config(d.get("agent", {})).items()
            if k.split(".")[0] not in KEPT}


def differing(mine: dict, theirs: dict) -> dict[str, tuple]:
    """{agent.<key>: (my value, their value)} for the agent settings in which two resolved
    configs differ in effect (in their hashed settings); a key a config does not hold (stored
    before the key existed) has the schema's default."""
    from dataclasses import asdict

    from predrl.experiment.config import Config, hashed_settings

    hm, ht = _agent_part(hashed_settings(mine)), _agent_part(hashed_settings(theirs))
    default = _agent_part(asdict(Config()))
    pm, pt = {**default, **_agent_part(mine)}, {**default, **_agent_part(theirs)}
    return {k: (pm.get(k), pt.get(k))
            for k in sorted(set(hm) | set(ht)) if hm.get(k) != ht.get(k)}


def pooled_lines(study: Study) -> list[str]:
    """One line per pooled config hash: its agents, the agent settings in which it differs from
    the config it is compared under, and that config."""
    lines = []
    runs = study.runs
    for own, to in sorted(study.pooled.items()):
        names = sorted(runs.loc[runs[OWN_HASH] == own, "agent"].unique(), key=agent_sort_key)
        diff = [f"{k} = {a} (theirs: {b})"
                for k, (a, b) in differing(study.configs[own], study.configs[to]).items()]
        lines.append(f"{', '.join(a.upper() for a in names)}: own agent settings (config "
                     f"`{own}`: {'; '.join(diff) or 'none'}); compared with the agents of config "
                     f"`{to}` (the configs differ only in agent settings, and no agent is in "
                     f"both).")
    return lines

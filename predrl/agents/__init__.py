"""Agents as plugins: the built-in parts every agent is composed of (`parts`), an agent as a
spec of those parts and the built-in agents (`spec`: mpc, rql, sql, rpv, rql_diag, rql_td),
the config's choices as enums of the engine's codes (`choices`), and the `Agent` built from a
config (`agent`). An agent from outside the package is a module of its own
(`predrl.contracts.agent`, docs/agents.md).

`Agent`, `make_agent` and `WORK` are loaded on first use, so that the schema can import
`choices` and `spec` without loading the engine.
"""

__all__ = ["WORK", "Agent", "make_agent"]


def __getattr__(name):
    if name in __all__:
        from predrl.agents import agent

        return getattr(agent, name)
    raise AttributeError(f"module 'predrl.agents' has no attribute {name!r}")

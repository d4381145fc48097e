"""The contracts of predrl's plugins, one module per kind, each checked before anything
compiles: `system` (a system module, predrl/systems/; docs/plugin-checks.md). An agent module
gets its `agent` contract here when agents become plugins.

Outside predrl/engine/ and predrl/systems/ on purpose: those files make the engine's
fingerprint (`engine.fingerprint`), and a change to a check must not recompile the engine.
"""

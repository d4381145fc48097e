"""Write docs/configuration.md from the schema: every key of
predrl/experiment/config.py's dataclasses, its
type, its default in the composed default config (system=endi), the values it allows and its
meaning, the comment beside the field in predrl/experiment/config.py.

    python docs/hooks/config_reference.py           # (re)write docs/configuration.md
    python docs/hooks/config_reference.py --check   # exit 1 if the committed page differs

`make docs` runs it before building the site; tests/test_docs.py checks the committed page.
"""

from __future__ import annotations

import inspect
import io
import json
import sys
import tokenize
import typing
from dataclasses import fields, is_dataclass
from pathlib import Path

PAGE = Path(__file__).resolve().parent.parent / "configuration.md"

HEAD = """# Configuration reference

Generated from the schema by `python docs/hooks/config_reference.py` (do not edit by hand:
`make docs` rewrites it, and the test suite fails when it differs from the schema). Every key
of the typed schema (`predrl/experiment/config.py`, registered with Hydra as `predrl_schema`),
its type,
its default in the composed default config (the schema with `system=endi`), the values it
allows where they are a fixed set, and its meaning (the comment beside the field; "paper:"
names the paper's symbol). Agent presets: `conf/agent/{mpc,rql,sql}.yaml` (`agent=<name>`);
systems: `conf/system/*.yaml` (`system=<name>`); reproduction profiles:
`conf/profile/{paper,rcognita}.yaml` (`profile=<name>`, see
[Reproduction choices](reproduction.md)). The agent and solver names and the baseline δ, s,
N have one home, `predrl/studies/baseline.py` (`AGENTS`, `SOLVERS`, `BASELINE`). Ranges that types
cannot express are checked by `predrl.experiment.config.validate` (one line naming key, value
and what is
allowed; exit status 2).
"""

TAIL = """
The config hash (`config=<h>` in paths) covers every key except the partition keys (agent,
sampling_time, step_multiplier, horizon), `experiment.runs`, `runner.*`, `study` and
`results_dir`: experiments that differ in anything that changes the numbers never share a
folder. Hydra's own settings (`hydra.*`, e.g. `hydra.run.dir`) are not part of it either; its
output folder is `<results_dir>/<study>/hydra/<time>/` (configs and logs of each job), and the
results never depend on it.
"""


def field_comments(cls) -> dict[str, str]:
    """The comment beside each field of a dataclass, with the comment-only lines that continue
    it (a comment-only line after a field without a comment is not the field's)."""
    src = inspect.getsource(cls)
    by_line: dict[int, str] = {}
    code_lines: set[int] = set()
    for tok in tokenize.generate_tokens(io.StringIO(src).readline):
        if tok.type == tokenize.COMMENT:
            by_line[tok.start[0]] = tok.string.lstrip("#").strip()
        elif tok.type not in (tokenize.NL, tokenize.NEWLINE, tokenize.INDENT, tokenize.DEDENT,
                              tokenize.ENDMARKER):
            code_lines.add(tok.start[0])
    names = {f.name for f in fields(cls)}
    out, current = {}, None
    for i, line in enumerate(src.splitlines(), start=1):
        stripped = line.strip()
        name = stripped.split(":", 1)[0].strip()
        if i in code_lines and name in names and ":" in stripped:
            current = name if i in by_line else None
            if current:
                out[name] = by_line[i]
        elif i in by_line and i not in code_lines and current:
            out[current] += " " + by_line[i]
        else:
            current = None
    return out


def allowed_values() -> dict[str, tuple[str, ...]]:
    from predrl.experiment.config import CHOICES, PREDICTORS, PROFILES
    from predrl.studies.baseline import AGENTS, SOLVERS

    return {"agent.name": tuple(AGENTS), "agent.solver": tuple(SOLVERS),
            "agent.predictor": tuple(PREDICTORS), "profile": tuple(PROFILES), **CHOICES}


def show(value) -> str:
    """A default as YAML would write it in flow style."""
    if value is None:
        return "null"
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, (list, dict)):
        return json.dumps(value, ensure_ascii=False).replace('"', "")
    if isinstance(value, float) and value and not 1e-3 <= abs(value) < 1e5:
        mant, exp = f"{value:e}".split("e")
        return f"{float(mant):g}e{int(exp)}"
    return str(value)


def type_name(cls, name: str) -> str:
    hint = typing.get_type_hints(cls)[name]
    return (getattr(hint, "__name__", None) if not typing.get_args(hint) else None) \
        or str(hint).replace("typing.", "")


def rows(cls, composed, prefix=""):
    from omegaconf import OmegaConf

    notes = field_comments(cls)
    for f in fields(cls):
        key = prefix + f.name
        default = getattr(cls(), f.name)
        if is_dataclass(default):
            yield from rows(type(default), composed, key + ".")
            continue
        value = OmegaConf.select(composed, key)
        if OmegaConf.is_config(value):
            value = OmegaConf.to_container(value)
        yield key, type_name(cls, f.name), show(value), notes.get(f.name, "")


def render() -> str:
    from predrl.experiment.config import Config, load_config

    composed = load_config([])
    allowed = allowed_values()
    lines = [HEAD, "| key | type | default | allowed | meaning |",
             "| --- | --- | --- | --- | --- |"]
    for key, typ, default, meaning in rows(Config, composed):
        choice = ", ".join(f"`{v}`" for v in allowed.get(key, ()))
        cell = meaning.replace("|", "\\|").replace("<", "&lt;")
        lines.append(f"| `{key}` | {typ.replace('|', chr(92) + '|')} | `{default}` | {choice} "
                     f"| {cell} |")
    return "\n".join(lines) + "\n" + TAIL


def main(argv: list[str]) -> int:
    text = render()
    if "--check" in argv:
        if not PAGE.is_file() or PAGE.read_text() != text:
            print(f"{PAGE} differs from the schema: run python docs/hooks/config_reference.py",
                  file=sys.stderr)
            return 1
        return 0
    PAGE.write_text(text)
    print(f"wrote {PAGE}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

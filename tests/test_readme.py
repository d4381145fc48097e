"""The README's configuration reference lists every key of the schema with its default."""

import re
from dataclasses import fields, is_dataclass
from pathlib import Path

from predrl.config import Config

README = Path(__file__).resolve().parent.parent / "README.md"


def schema_defaults(cls, prefix=""):
    obj = cls()
    for f in fields(cls):
        v = getattr(obj, f.name)
        if is_dataclass(v):
            yield from schema_defaults(type(v), prefix + f.name + ".")
        else:
            yield prefix + f.name, v


def test_configuration_reference_matches_the_schema():
    rows = dict(re.findall(r"^\| `([A-Za-z_.]+)` \| `([^`]*)` \|", README.read_text(), re.M))
    for key, default in schema_defaults(Config):
        assert key in rows, f"README configuration reference lacks {key}"
        shown = rows[key]
        if default is None:
            assert shown == "null", key
        elif isinstance(default, bool):
            assert shown == str(default).lower(), key
        elif isinstance(default, (int, float)):
            assert float(shown) == float(default), f"{key}: README {shown}, schema {default}"
        elif isinstance(default, list):
            assert [float(x) for x in shown.strip("[]").split(",")] == default, key
        else:
            assert shown == default, key

"""Packaging beside pyproject.toml: conf/ and sweeps/ stay at the top of the checkout and ship
inside the installed package as predrl/conf and predrl/sweeps (every sub-folder and YAML file
found here; `predrl.experiment.config.data_dir` looks there first, then beside the package)."""

from pathlib import Path

from setuptools import find_packages, setup


def data_packages(package: str, folder: str) -> dict[str, str]:
    root = Path(folder)
    dirs = [root, *sorted(p for p in root.rglob("*") if p.is_dir() and p.name != "__pycache__")]
    return {".".join([package, *d.relative_to(root).parts]): d.as_posix() for d in dirs}


MAPPED = {**data_packages("predrl.conf", "conf"), **data_packages("predrl.sweeps", "sweeps")}

setup(
    packages=[*find_packages(include=["predrl", "predrl.*", "analysis", "analysis.*"]), *MAPPED],
    package_dir=MAPPED,
    package_data={p: ["*.yaml"] for p in MAPPED},
)

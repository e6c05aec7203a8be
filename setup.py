"""Build script: the package, with the top-level data folders mapped in as package data.

``models/`` and ``scenarios/`` stay at the repository's top level (the project's layout fixes
them); at build time they are mapped into the package as ``workbench/_data/models`` and
``workbench/_data/scenarios``, so a wheel carries their contents and the workbench reads them
through ``importlib.resources`` (``workbench.robot.prototype.data_dir``). Everything else is in
``pyproject.toml``.
"""

from setuptools import find_packages, setup

#: Top-level data folders and the package each is mapped to in the wheel.
DATA = {"workbench._data.models": "models", "workbench._data.scenarios": "scenarios"}

setup(
    packages=find_packages(include=["workbench*"]) + list(DATA),
    package_dir=DATA,
    package_data={**{name: ["**/*"] for name in DATA}, "workbench": ["**/*.c", "**/*.h", "**/*.inc"]},
)

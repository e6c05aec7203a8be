"""The workbench's packaged data: in a wheel, the top-level ``models/`` and ``scenarios/`` folders.

The folders stay at the repository's top level; ``setup.py`` maps them in here at build time
(``workbench/_data/models``, ``workbench/_data/scenarios``), and
:func:`workbench.robot.prototype.data_dir` reads them through ``importlib.resources``. In a source
checkout (an editable install) this package is empty and the top-level folders are used.
"""

__all__: list[str] = []

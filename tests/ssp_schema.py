"""The SSP 1.0 schema (tests/data/ssp-schema, from the Modelica Association's SSP standard, v1.0.1) as a validator.

:func:`assert_valid_ssp` checks an archive's ``SystemStructure.ssd`` against it with lxml; ``conftest.py``
applies it to every archive the tests export.
"""

from __future__ import annotations

import zipfile
from functools import lru_cache
from pathlib import Path

SCHEMA_DIR = Path(__file__).resolve().parent / "data" / "ssp-schema"


@lru_cache(maxsize=1)
def _schema():
    from lxml import etree

    return etree.XMLSchema(etree.parse(str(SCHEMA_DIR / "SystemStructureDescription.xsd")))


def ssd_errors(ssd: bytes) -> list[str]:
    """The schema's complaints about an SSD document (empty when it is valid)."""
    from lxml import etree

    schema = _schema()
    ok = schema.validate(etree.fromstring(ssd))
    return [] if ok else [f"line {e.line}: {e.message}" for e in schema.error_log]


def assert_valid_ssp(path: str | Path) -> None:
    """Fail when the archive's SystemStructure.ssd does not validate against the SSP 1.0 schema."""
    with zipfile.ZipFile(path) as z:
        errors = ssd_errors(z.read("SystemStructure.ssd"))
    assert errors == [], f"{path}: SystemStructure.ssd against the SSP 1.0 schema: {errors}"

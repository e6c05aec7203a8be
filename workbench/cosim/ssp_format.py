"""The SSP 1.0 vocabulary shared by the exporter and the importer: XML namespaces and element names."""

import xml.etree.ElementTree as ET

__all__ = ["NS", "WB_ANNOTATION", "KIND_TAG", "q"]

#: XML namespaces of SSP 1.0, the OSP annotations and the workbench's annotation.
NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
    "wb": "https://github.com/3prs-workbench/ssp-annotation",
}
#: Type of the workbench's annotation.
WB_ANNOTATION = "org.3prs-workbench.scenario"

for _p, _u in NS.items():
    ET.register_namespace(_p, _u)


def q(tag: str) -> str:
    """The ElementTree name of ``prefix:tag`` (``{namespace}tag``)."""
    p, _, t = tag.partition(":")
    return f"{{{NS[p]}}}{t}"


#: SSP connector element of each variable kind.
KIND_TAG = {"real": "Real", "integer": "Integer", "boolean": "Boolean", "string": "String"}

"""FMI 3's ``sources/buildDescription.xml`` for the native controller FMU.

The C of the FMI 2.0 and FMI 3.0 entry points is in ``native_fmi2.c`` and
``native_fmi3.c`` next to this module (see :func:`workbench.fmu.native_build.c_file`).
"""

__all__ = ["BUILD_DESCRIPTION"]

BUILD_DESCRIPTION = """<?xml version="1.0" encoding="UTF-8"?>
<fmiBuildDescription fmiVersion="3.0">
  <BuildConfiguration modelIdentifier="%s">
    <SourceFileSet language="C99">
      <SourceFile name="controller.c"/>
    </SourceFileSet>
  </BuildConfiguration>
</fmiBuildDescription>
"""

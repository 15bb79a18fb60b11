<?xml version="1.0" encoding="UTF-8"?>
<!-- Build description in the FMI 3.0 format that FMI 2.0.4 recommends for sources/:
     one translation unit, the FMI 2.0 headers beside it. -->
<fmiBuildDescription fmiVersion="3.0">
  <BuildConfiguration modelIdentifier="@MODEL_IDENTIFIER@">
    <SourceFileSet language="C99">
      <SourceFile name="fmu.c"/>
    </SourceFileSet>
  </BuildConfiguration>
</fmiBuildDescription>

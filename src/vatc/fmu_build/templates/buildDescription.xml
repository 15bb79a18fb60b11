<?xml version="1.0" encoding="UTF-8"?>
<!-- Build description in the format FMI 3.0 defines (and FMI 2.0.4 recommends) for sources/:
     one translation unit, the FMI headers beside it. -->
<fmiBuildDescription fmiVersion="3.0">
  <BuildConfiguration modelIdentifier="@MODEL_IDENTIFIER@">
    <SourceFileSet language="C99">
      <SourceFile name="fmu.c"/>
    </SourceFileSet>
  </BuildConfiguration>
</fmiBuildDescription>

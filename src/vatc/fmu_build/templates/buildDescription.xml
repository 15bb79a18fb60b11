<?xml version="1.0" encoding="UTF-8"?>
<!-- Build description in the format FMI 3.0 defines (and FMI 2.0.4 recommends) for sources/:
     one translation unit, the FMI headers beside it; compilerOptions: the optimisation level
     vatc compiled it at (chosen by the size of the generated code). -->
<fmiBuildDescription fmiVersion="3.0">
  <BuildConfiguration modelIdentifier="@MODEL_IDENTIFIER@">
    <SourceFileSet language="C99" compilerOptions="@OPTIMIZATION@">
      <SourceFile name="fmu.c"/>
    </SourceFileSet>
  </BuildConfiguration>
</fmiBuildDescription>

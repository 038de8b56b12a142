<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="ComplexNonlinear" guid="{0b7d9e51-corpet-complex-nonlinear-v1}"
  description="x' = p sin(x) x + q cos(x)^2 ln(1 + x^2) + u + d" generationTool="corpet_cosim" variableNamingConvention="structured"
  numberOfEventIndicators="0">
  <ModelExchange modelIdentifier="ComplexNonlinear" canGetAndSetFMUstate="true" canSerializeFMUstate="true"
    canNotUseMemoryManagementFunctions="true" canBeInstantiatedOnlyOncePerProcess="false">
    <SourceFiles>
      <File name="fmi2_core.c"/>
      <File name="model.c"/>
    </SourceFiles>
  </ModelExchange>
  <CoSimulation modelIdentifier="ComplexNonlinear" canHandleVariableCommunicationStepSize="true"
    canGetAndSetFMUstate="true" canSerializeFMUstate="true" canNotUseMemoryManagementFunctions="true"
    canBeInstantiatedOnlyOncePerProcess="false" canInterpolateInputs="false" maxOutputDerivativeOrder="0">
    <SourceFiles>
      <File name="fmi2_core.c"/>
      <File name="model.c"/>
    </SourceFiles>
  </CoSimulation>
  <UnitDefinitions><Unit name="s"><BaseUnit s="1"/></Unit></UnitDefinitions>
  <DefaultExperiment startTime="0" stopTime="10" stepSize="0.001"/>
  <ModelVariables>
    <!-- 1 --><ScalarVariable name="x" valueReference="0" causality="output" variability="continuous" initial="exact" description="state, the output"><Real start="0"/></ScalarVariable>
    <!-- 2 --><ScalarVariable name="der(x)" valueReference="1" causality="local" variability="continuous" initial="calculated"><Real derivative="1"/></ScalarVariable>
    <!-- 3 --><ScalarVariable name="u" valueReference="2" causality="input" variability="continuous" description="control input"><Real start="0"/></ScalarVariable>
    <!-- 4 --><ScalarVariable name="d" valueReference="3" causality="input" variability="continuous" description="disturbance input"><Real start="0"/></ScalarVariable>
    <!-- 5 --><ScalarVariable name="p" valueReference="4" causality="parameter" variability="fixed" initial="exact"><Real start="0.1"/></ScalarVariable>
    <!-- 6 --><ScalarVariable name="q" valueReference="5" causality="parameter" variability="fixed" initial="exact"><Real start="1"/></ScalarVariable>
    <!-- 7 --><ScalarVariable name="internalMaxStep" valueReference="1000" causality="parameter" variability="fixed" initial="exact" description="maximal internal RK4 step of doStep"><Real start="0.001" unit="s"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs><Unknown index="1" dependencies=""/></Outputs>
    <Derivatives><Unknown index="2"/></Derivatives>
    <InitialUnknowns><Unknown index="2"/></InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>

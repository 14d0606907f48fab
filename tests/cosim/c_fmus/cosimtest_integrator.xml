<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="cosimtest_integrator"
  guid="{5b0e2d4c-7a61-4f1b-9c3e-2d8a6b4f0c11}"
  description="Test FMU in C: exact integral of an interpolated input, and a polynomial source"
  generationTool="hand-written (tests/cosim/c_fmus)" variableNamingConvention="flat"
  numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="cosimtest_integrator" canInterpolateInputs="true"
    maxOutputDerivativeOrder="2" canHandleVariableCommunicationStepSize="true"
    canNotUseMemoryManagementFunctions="true"/>
  <DefaultExperiment startTime="0" stopTime="1" stepSize="0.001"/>
  <ModelVariables>
    <!-- 1 --><ScalarVariable name="time" valueReference="0" causality="independent" variability="continuous"><Real/></ScalarVariable>
    <!-- 2 --><ScalarVariable name="u" valueReference="1" causality="input" variability="continuous"><Real start="0"/></ScalarVariable>
    <!-- 3 --><ScalarVariable name="y" valueReference="2" causality="output" variability="continuous" initial="exact"><Real start="0"/></ScalarVariable>
    <!-- 4 --><ScalarVariable name="u_end" valueReference="3" causality="output" variability="continuous" initial="calculated" description="the input at the step's end, as the FMU reconstructed it"><Real/></ScalarVariable>
    <!-- 5 --><ScalarVariable name="du_seen" valueReference="4" causality="output" variability="continuous" initial="exact" description="the input derivative of the last step"><Real start="0"/></ScalarVariable>
    <!-- 6 --><ScalarVariable name="source" valueReference="5" causality="output" variability="continuous" initial="calculated"><Real/></ScalarVariable>
    <!-- 7 --><ScalarVariable name="offset" valueReference="6" causality="parameter" variability="fixed"><Real start="0"/></ScalarVariable>
    <!-- 8 --><ScalarVariable name="slope_per_s" valueReference="7" causality="parameter" variability="fixed"><Real start="0"/></ScalarVariable>
    <!-- 9 --><ScalarVariable name="curvature_per_s2" valueReference="8" causality="parameter" variability="fixed"><Real start="0"/></ScalarVariable>
    <!-- 10 --><ScalarVariable name="n_derivative_sets" valueReference="0" causality="output" variability="discrete" initial="exact"><Integer start="0"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="3"/>
      <Unknown index="4"/>
      <Unknown index="5"/>
      <Unknown index="6"/>
      <Unknown index="10"/>
    </Outputs>
    <InitialUnknowns>
      <Unknown index="4"/>
      <Unknown index="6"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>

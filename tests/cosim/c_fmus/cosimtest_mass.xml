<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="cosimtest_mass"
  guid="{9a4c1e70-3b2d-4f86-a1e5-7c0d2b9f4e21}"
  description="Test FMU in C, model exchange only: one mass of a chain of masses and springs"
  generationTool="hand-written (tests/cosim/c_fmus)" variableNamingConvention="flat"
  numberOfEventIndicators="1">
  <ModelExchange modelIdentifier="cosimtest_mass" completedIntegratorStepNotNeeded="false"
    canNotUseMemoryManagementFunctions="true"/>
  <UnitDefinitions>
    <Unit name="m"><BaseUnit m="1"/></Unit>
    <Unit name="m/s"><BaseUnit m="1" s="-1"/></Unit>
    <Unit name="m/s2"><BaseUnit m="1" s="-2"/></Unit>
    <Unit name="kg"><BaseUnit kg="1"/></Unit>
    <Unit name="N"><BaseUnit kg="1" m="1" s="-2"/></Unit>
    <Unit name="N/m"><BaseUnit kg="1" s="-2"/></Unit>
    <Unit name="N.s/m"><BaseUnit kg="1" s="-1"/></Unit>
    <Unit name="N.s"><BaseUnit kg="1" m="1" s="-1"/></Unit>
    <Unit name="s"><BaseUnit s="1"/></Unit>
  </UnitDefinitions>
  <DefaultExperiment startTime="0" stopTime="2"/>
  <ModelVariables>
    <!-- 1 --><ScalarVariable name="x_m" valueReference="0" causality="output" variability="continuous" initial="calculated"><Real unit="m"/></ScalarVariable>
    <!-- 2 --><ScalarVariable name="der(x_m)" valueReference="1" causality="local" variability="continuous" initial="calculated"><Real unit="m/s" derivative="1"/></ScalarVariable>
    <!-- 3 --><ScalarVariable name="v_mps" valueReference="2" causality="output" variability="continuous" initial="calculated"><Real unit="m/s"/></ScalarVariable>
    <!-- 4 --><ScalarVariable name="der(v_mps)" valueReference="3" causality="local" variability="continuous" initial="calculated"><Real unit="m/s2" derivative="3"/></ScalarVariable>
    <!-- 5 --><ScalarVariable name="m_kg" valueReference="4" causality="parameter" variability="fixed"><Real unit="kg" start="1" min="1e-6"/></ScalarVariable>
    <!-- 6 --><ScalarVariable name="k_ground_N_per_m" valueReference="5" causality="parameter" variability="fixed"><Real unit="N/m" start="100" min="0"/></ScalarVariable>
    <!-- 7 --><ScalarVariable name="k_coupling_N_per_m" valueReference="6" causality="parameter" variability="fixed"><Real unit="N/m" start="0" min="0"/></ScalarVariable>
    <!-- 8 --><ScalarVariable name="c_Ns_per_m" valueReference="7" causality="parameter" variability="fixed"><Real unit="N.s/m" start="0" min="0"/></ScalarVariable>
    <!-- 9 --><ScalarVariable name="x0_m" valueReference="8" causality="parameter" variability="fixed"><Real unit="m" start="0"/></ScalarVariable>
    <!-- 10 --><ScalarVariable name="v0_mps" valueReference="9" causality="parameter" variability="fixed"><Real unit="m/s" start="0"/></ScalarVariable>
    <!-- 11 --><ScalarVariable name="x_other_m" valueReference="10" causality="input" variability="continuous"><Real unit="m" start="0"/></ScalarVariable>
    <!-- 12 --><ScalarVariable name="force_in_N" valueReference="11" causality="input" variability="continuous"><Real unit="N" start="0"/></ScalarVariable>
    <!-- 13 --><ScalarVariable name="spring_force_N" valueReference="12" causality="output" variability="continuous" initial="calculated"><Real unit="N"/></ScalarVariable>
    <!-- 14 --><ScalarVariable name="wall_m" valueReference="13" causality="parameter" variability="fixed"><Real unit="m" start="1e300"/></ScalarVariable>
    <!-- 15 --><ScalarVariable name="e" valueReference="14" causality="parameter" variability="fixed"><Real start="0.8" min="0" max="1"/></ScalarVariable>
    <!-- 16 --><ScalarVariable name="kick_period_s" valueReference="15" causality="parameter" variability="fixed"><Real unit="s" start="0" min="0"/></ScalarVariable>
    <!-- 17 --><ScalarVariable name="kick_N_s" valueReference="16" causality="parameter" variability="fixed"><Real unit="N.s" start="1"/></ScalarVariable>
    <!-- 18 --><ScalarVariable name="bounces" valueReference="0" causality="output" variability="discrete" initial="exact"><Integer start="0"/></ScalarVariable>
    <!-- 19 --><ScalarVariable name="kicks" valueReference="1" causality="output" variability="discrete" initial="exact"><Integer start="0"/></ScalarVariable>
    <!-- 20 --><ScalarVariable name="ground_offset_m" valueReference="17" causality="input" variability="discrete"><Real unit="m" start="0"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="1" dependencies="1"/>
      <Unknown index="3" dependencies="3"/>
      <Unknown index="13" dependencies="1 11"/>
      <Unknown index="18" dependencies=""/>
      <Unknown index="19" dependencies=""/>
    </Outputs>
    <Derivatives>
      <Unknown index="2" dependencies="3"/>
      <Unknown index="4" dependencies="1 3 11 12 20"/>
    </Derivatives>
    <InitialUnknowns>
      <Unknown index="1"/>
      <Unknown index="2"/>
      <Unknown index="3"/>
      <Unknown index="4"/>
      <Unknown index="13"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>

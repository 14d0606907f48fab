<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="cosimtest_fmi3_ball"
  instantiationToken="{5d2e8a41-7b3c-4f19-a6d0-c4e2b8f17a35}"
  description="Test FMU in C, FMI 3.0 model exchange only: a bouncing ball with a sampled height"
  generationTool="hand-written (tests/cosim/c_fmus)" variableNamingConvention="flat">
  <ModelExchange modelIdentifier="cosimtest_fmi3_ball" needsCompletedIntegratorStep="true"/>
  <UnitDefinitions>
    <Unit name="m"><BaseUnit m="1"/></Unit>
    <Unit name="m/s"><BaseUnit m="1" s="-1"/></Unit>
    <Unit name="m/s2"><BaseUnit m="1" s="-2"/></Unit>
    <Unit name="s"><BaseUnit s="1"/></Unit>
  </UnitDefinitions>
  <DefaultExperiment startTime="0" stopTime="2"/>
  <ModelVariables>
    <Float64 name="time" valueReference="0" causality="independent" variability="continuous" unit="s"/>
    <Float64 name="h_m" valueReference="1" causality="output" variability="continuous" initial="calculated" unit="m" description="height (a continuous state)"/>
    <Float64 name="der(h_m)" valueReference="2" causality="local" variability="continuous" initial="calculated" unit="m/s" derivative="1"/>
    <Float64 name="v_mps" valueReference="3" causality="output" variability="continuous" initial="calculated" unit="m/s" description="velocity, upwards (a continuous state)"/>
    <Float64 name="der(v_mps)" valueReference="4" causality="local" variability="continuous" initial="calculated" unit="m/s2" derivative="3"/>
    <Float64 name="g_mps2" valueReference="5" causality="parameter" variability="fixed" start="9.81" unit="m/s2" description="gravity"/>
    <Float64 name="e" valueReference="6" causality="parameter" variability="fixed" start="0.8" min="0" max="1" description="coefficient of restitution"/>
    <Float64 name="h0_m" valueReference="7" causality="parameter" variability="fixed" start="1" unit="m" description="initial height"/>
    <Float64 name="v0_mps" valueReference="8" causality="parameter" variability="fixed" start="0" unit="m/s" description="initial velocity"/>
    <Float64 name="sample_period_s" valueReference="9" causality="parameter" variability="fixed" start="0" min="0" unit="s" description="h_sampled_m takes h at each multiple of it (0 = never)"/>
    <Int32 name="stop_after_bounces" valueReference="10" causality="parameter" variability="fixed" start="0" min="0" description="end the simulation at this bounce (0 = never)"/>
    <Float64 name="kick_mps" valueReference="11" causality="parameter" variability="fixed" start="1" unit="m/s" description="velocity added per kick"/>
    <Float64 name="discard_at_s" valueReference="22" causality="parameter" variability="fixed" start="0" min="0" unit="s" description="fmi3GetContinuousStateDerivatives returns fmi3Discard from this time on (0 = never)"/>
    <Float64 name="accel_in_mps2" valueReference="12" causality="input" variability="continuous" start="0" unit="m/s2" description="acceleration added to gravity"/>
    <Float64 name="floor_m" valueReference="13" causality="input" variability="continuous" start="0" unit="m" description="height of the floor"/>
    <Int32 name="kicks" valueReference="14" causality="input" variability="discrete" start="0" description="raising it by n adds n * kick_mps to v (in event or initialization mode only)"/>
    <Int32 name="bounces" valueReference="15" causality="output" variability="discrete" initial="exact" start="0"/>
    <Float64 name="h_sampled_m" valueReference="16" causality="output" variability="discrete" initial="calculated" unit="m" description="h at the last sample time (h0_m before the first)"/>
    <Int32 name="n_samples" valueReference="17" causality="output" variability="discrete" initial="exact" start="0"/>
    <Int32 name="completed_steps" valueReference="18" causality="output" variability="discrete" initial="exact" start="0" description="fmi3CompletedIntegratorStep calls"/>
    <Float64 name="floor_distance_m" valueReference="19" causality="local" variability="continuous" initial="calculated" unit="m" description="h_m - floor_m: the event indicator"/>
    <Boolean name="odd_bounces" valueReference="20" causality="output" variability="discrete" initial="calculated" description="bounces is odd"/>
    <Boolean name="hold_samples" valueReference="21" causality="input" variability="discrete" start="false" description="while true, a sample leaves h_sampled_m as it is (in event or initialization mode only)"/>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="1" dependencies="1"/>
    <Output valueReference="3" dependencies="3"/>
    <Output valueReference="15"/>
    <Output valueReference="16"/>
    <Output valueReference="17"/>
    <Output valueReference="18"/>
    <Output valueReference="20" dependencies=""/>
    <ContinuousStateDerivative valueReference="2" dependencies="3"/>
    <ContinuousStateDerivative valueReference="4" dependencies="12"/>
    <InitialUnknown valueReference="1"/>
    <InitialUnknown valueReference="2"/>
    <InitialUnknown valueReference="3"/>
    <InitialUnknown valueReference="4"/>
    <InitialUnknown valueReference="16"/>
    <InitialUnknown valueReference="20"/>
    <EventIndicator valueReference="19" dependencies="1 13"/>
  </ModelStructure>
</fmiModelDescription>

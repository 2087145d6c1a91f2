<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="ScanTrajectory" instantiationToken="{9b301205-33d2-517b-b138-dd222d228a5e}" description="Back-and-forth scan 0 -&gt; L -&gt; 0 with a jerk-limited (third-order) profile, evaluated in closed form at any time" generationTool="wafer-fmu 0.1.0 (revision REVISION)" variableNamingConvention="flat">
  <CoSimulation modelIdentifier="ScanTrajectory" needsExecutionTool="false" canBeInstantiatedOnlyOncePerProcess="false" canGetAndSetFMUState="true" canSerializeFMUState="true" providesDirectionalDerivatives="false" providesAdjointDerivatives="false" providesPerElementDependencies="false" canHandleVariableCommunicationStepSize="true" maxOutputDerivativeOrder="0" providesIntermediateUpdate="false" mightReturnEarlyFromDoStep="false" canReturnEarlyAfterIntermediateUpdate="false" hasEventMode="false" providesEvaluateDiscreteStates="false"/>
  <UnitDefinitions>
    <Unit name="m"><BaseUnit m="1"/></Unit>
    <Unit name="m/s"><BaseUnit m="1" s="-1"/></Unit>
    <Unit name="m/s2"><BaseUnit m="1" s="-2"/></Unit>
    <Unit name="m/s3"><BaseUnit m="1" s="-3"/></Unit>
    <Unit name="s"><BaseUnit s="1"/></Unit>
  </UnitDefinitions>
  <LogCategories>
    <Category name="logStatusError" description="Errors: rejected calls and arguments"/>
    <Category name="logStatusWarning" description="Warnings, e.g. parameters outside a theorem&apos;s conditions"/>
    <Category name="logEvents" description="Lifecycle: instantiation, initialization, reset, termination"/>
    <Category name="logCalls" description="Every FMI call that changes the instance (verbose)"/>
  </LogCategories>
  <DefaultExperiment startTime="0.0" stopTime="6.796" stepSize="0.001"/>
  <ModelVariables>
    <Float64 name="time" valueReference="0" description="Simulation time (the independent variable)" causality="independent" variability="continuous" unit="s"/>
    <Float64 name="position" valueReference="1000" description="Reference position r" causality="output" variability="continuous" initial="calculated" unit="m"/>
    <Float64 name="velocity" valueReference="1001" description="Reference velocity r&apos;" causality="output" variability="continuous" initial="calculated" unit="m/s"/>
    <Float64 name="acceleration" valueReference="1002" description="Reference acceleration r&apos;&apos;" causality="output" variability="continuous" initial="calculated" unit="m/s2"/>
    <Float64 name="jerk" valueReference="1003" description="Reference jerk r&apos;&apos;&apos; (piecewise constant)" causality="output" variability="discrete" initial="calculated" unit="m/s3"/>
    <Float64 name="scan_length" valueReference="1004" description="Stroke L of the scan 0 -&gt; L -&gt; 0" causality="parameter" variability="fixed" unit="m" min="1e-6" max="10.0" start="0.04"/>
    <Float64 name="scan_velocity" valueReference="1005" description="Constant scan velocity (peak velocity of each move); must be reachable within the stroke" causality="parameter" variability="fixed" unit="m/s" min="1e-6" max="10.0" start="0.032"/>
    <Float64 name="max_acceleration" valueReference="1006" description="Acceleration limit of the profile" causality="parameter" variability="fixed" unit="m/s2" min="1e-6" max="1000.0" start="0.5"/>
    <Float64 name="max_jerk" valueReference="1007" description="Jerk limit of the profile" causality="parameter" variability="fixed" unit="m/s3" min="1e-6" max="1000000.0" start="50.0"/>
    <Float64 name="dwell_time" valueReference="1008" description="Standstill before each move and at the end of the scan" causality="parameter" variability="fixed" unit="s" min="0.0" max="1000.0" start="0.3"/>
    <Int32 name="cycles" valueReference="2000" description="Number of back-and-forth cycles" causality="parameter" variability="fixed" min="1" max="100000" start="2"/>
    <Float64 name="duration" valueReference="1009" description="Total scan time: cycles (2 dwell + 2 move) + dwell (6.796 s with the defaults)" causality="calculatedParameter" variability="fixed" initial="calculated" unit="s"/>
    <Float64 name="move_time" valueReference="1010" description="Duration of one move 0 -&gt; L (1.324 s with the defaults)" causality="calculatedParameter" variability="fixed" initial="calculated" unit="s"/>
    <Float64 name="sample_period" valueReference="1011" description="Grid t_0 + k T of the reference&apos;s samples: a communication point within 1e-6 T of a grid instant is evaluated at exactly that instant, so a master&apos;s rounding of time changes no value; other points are evaluated where they are" causality="parameter" variability="fixed" unit="s" min="1e-9" max="1000.0" start="0.001"/>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="1000" dependencies="0" dependenciesKind="dependent"/>
    <Output valueReference="1001" dependencies="0" dependenciesKind="dependent"/>
    <Output valueReference="1002" dependencies="0" dependenciesKind="dependent"/>
    <Output valueReference="1003" dependencies="0" dependenciesKind="dependent"/>
    <InitialUnknown valueReference="1000"/>
    <InitialUnknown valueReference="1001"/>
    <InitialUnknown valueReference="1002"/>
    <InitialUnknown valueReference="1003"/>
    <InitialUnknown valueReference="1009"/>
    <InitialUnknown valueReference="1010"/>
  </ModelStructure>
</fmiModelDescription>

<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="ScanTrajectory" guid="{9b301205-33d2-517b-b138-dd222d228a5e}" description="Back-and-forth scan 0 -&gt; L -&gt; 0 with a jerk-limited (third-order) profile, evaluated in closed form at any time" generationTool="wafer-fmu 0.1.0 (revision REVISION)" variableNamingConvention="flat" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="ScanTrajectory" needsExecutionTool="false" canHandleVariableCommunicationStepSize="true" canInterpolateInputs="false" maxOutputDerivativeOrder="0" canRunAsynchronuously="false" canBeInstantiatedOnlyOncePerProcess="false" canNotUseMemoryManagementFunctions="true" canGetAndSetFMUstate="true" canSerializeFMUstate="true" providesDirectionalDerivative="false"/>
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
    <!-- index 1 -->
    <ScalarVariable name="position" valueReference="0" description="Reference position r" causality="output" variability="continuous" initial="calculated">
      <Real unit="m"/>
    </ScalarVariable>
    <!-- index 2 -->
    <ScalarVariable name="velocity" valueReference="1" description="Reference velocity r&apos;" causality="output" variability="continuous" initial="calculated">
      <Real unit="m/s"/>
    </ScalarVariable>
    <!-- index 3 -->
    <ScalarVariable name="acceleration" valueReference="2" description="Reference acceleration r&apos;&apos;" causality="output" variability="continuous" initial="calculated">
      <Real unit="m/s2"/>
    </ScalarVariable>
    <!-- index 4 -->
    <ScalarVariable name="jerk" valueReference="3" description="Reference jerk r&apos;&apos;&apos; (piecewise constant)" causality="output" variability="discrete" initial="calculated">
      <Real unit="m/s3"/>
    </ScalarVariable>
    <!-- index 5 -->
    <ScalarVariable name="scan_length" valueReference="4" description="Stroke L of the scan 0 -&gt; L -&gt; 0" causality="parameter" variability="fixed">
      <Real unit="m" min="1e-6" max="10.0" start="0.04"/>
    </ScalarVariable>
    <!-- index 6 -->
    <ScalarVariable name="scan_velocity" valueReference="5" description="Constant scan velocity (peak velocity of each move); must be reachable within the stroke" causality="parameter" variability="fixed">
      <Real unit="m/s" min="1e-6" max="10.0" start="0.032"/>
    </ScalarVariable>
    <!-- index 7 -->
    <ScalarVariable name="max_acceleration" valueReference="6" description="Acceleration limit of the profile" causality="parameter" variability="fixed">
      <Real unit="m/s2" min="1e-6" max="1000.0" start="0.5"/>
    </ScalarVariable>
    <!-- index 8 -->
    <ScalarVariable name="max_jerk" valueReference="7" description="Jerk limit of the profile" causality="parameter" variability="fixed">
      <Real unit="m/s3" min="1e-6" max="1000000.0" start="50.0"/>
    </ScalarVariable>
    <!-- index 9 -->
    <ScalarVariable name="dwell_time" valueReference="8" description="Standstill before each move and at the end of the scan" causality="parameter" variability="fixed">
      <Real unit="s" min="0.0" max="1000.0" start="0.3"/>
    </ScalarVariable>
    <!-- index 10 -->
    <ScalarVariable name="cycles" valueReference="0" description="Number of back-and-forth cycles" causality="parameter" variability="fixed">
      <Integer min="1" max="100000" start="2"/>
    </ScalarVariable>
    <!-- index 11 -->
    <ScalarVariable name="duration" valueReference="9" description="Total scan time: cycles (2 dwell + 2 move) + dwell (6.796 s with the defaults)" causality="calculatedParameter" variability="fixed" initial="calculated">
      <Real unit="s"/>
    </ScalarVariable>
    <!-- index 12 -->
    <ScalarVariable name="move_time" valueReference="10" description="Duration of one move 0 -&gt; L (1.324 s with the defaults)" causality="calculatedParameter" variability="fixed" initial="calculated">
      <Real unit="s"/>
    </ScalarVariable>
    <!-- index 13 -->
    <ScalarVariable name="sample_period" valueReference="11" description="Grid t_0 + k T of the reference&apos;s samples: a communication point within 1e-6 T of a grid instant is evaluated at exactly that instant, so a master&apos;s rounding of time changes no value; other points are evaluated where they are" causality="parameter" variability="fixed">
      <Real unit="s" min="1e-9" max="1000.0" start="0.001"/>
    </ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="1" dependencies=""/>
      <Unknown index="2" dependencies=""/>
      <Unknown index="3" dependencies=""/>
      <Unknown index="4" dependencies=""/>
    </Outputs>
    <InitialUnknowns>
      <Unknown index="1"/>
      <Unknown index="2"/>
      <Unknown index="3"/>
      <Unknown index="4"/>
      <Unknown index="11"/>
      <Unknown index="12"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>

<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="WaferStageController" instantiationToken="{a4e772a9-b4bd-5a23-ad7c-1bb168df29d8}" description="Sampled-data wafer-stage controller: PID, conventional SMC, fractional-order super-twisting (FOSTA) or adaptive neural network + FOSTA (ANN-FSA). Samples its inputs at k T and updates its outputs at (k+1) T (one-sample computational delay, no direct feedthrough)." generationTool="wafer-fmu 0.1.0 (revision REVISION)" variableNamingConvention="flat">
  <CoSimulation modelIdentifier="WaferStageController" needsExecutionTool="false" canBeInstantiatedOnlyOncePerProcess="false" canGetAndSetFMUState="true" canSerializeFMUState="true" providesDirectionalDerivatives="false" providesAdjointDerivatives="false" providesPerElementDependencies="false" canHandleVariableCommunicationStepSize="true" maxOutputDerivativeOrder="0" providesIntermediateUpdate="false" mightReturnEarlyFromDoStep="false" canReturnEarlyAfterIntermediateUpdate="false" hasEventMode="true" providesEvaluateDiscreteStates="false"/>
  <ScheduledExecution modelIdentifier="WaferStageController" needsExecutionTool="false" canBeInstantiatedOnlyOncePerProcess="false" canGetAndSetFMUState="true" canSerializeFMUState="true" providesDirectionalDerivatives="false" providesAdjointDerivatives="false" providesPerElementDependencies="false"/>
  <UnitDefinitions>
    <Unit name="1/s"><BaseUnit s="-1"/></Unit>
    <Unit name="A"><BaseUnit A="1"/></Unit>
    <Unit name="A/m"><BaseUnit A="1" m="-1"/></Unit>
    <Unit name="Hz"><BaseUnit s="-1"/></Unit>
    <Unit name="m"><BaseUnit m="1"/></Unit>
    <Unit name="m/(s2.A)"><BaseUnit A="-1" m="1" s="-2"/></Unit>
    <Unit name="m/s"><BaseUnit m="1" s="-1"/></Unit>
    <Unit name="m/s2"><BaseUnit m="1" s="-2"/></Unit>
    <Unit name="s"><BaseUnit s="1"/></Unit>
  </UnitDefinitions>
  <TypeDefinitions>
    <EnumerationType name="Algorithm" description="Control law of the controller">
      <Item name="PID" value="1" description="Series PID, Tustin-discretised, designed for a crossover frequency"/>
      <Item name="SMC" value="2" description="Conventional sliding-mode control with a boundary layer"/>
      <Item name="FOSTA" value="3" description="Fractional-order super-twisting algorithm"/>
      <Item name="ANN_FSA" value="4" description="Adaptive RBF neural network + fractional-order super-twisting (the paper&apos;s controller)"/>
    </EnumerationType>
  </TypeDefinitions>
  <LogCategories>
    <Category name="logStatusError" description="Errors: rejected calls and arguments"/>
    <Category name="logStatusWarning" description="Warnings, e.g. parameters outside a theorem&apos;s conditions"/>
    <Category name="logEvents" description="Lifecycle: instantiation, initialization, reset, termination"/>
    <Category name="logCalls" description="Every FMI call that changes the instance (verbose)"/>
  </LogCategories>
  <DefaultExperiment startTime="0.0" stopTime="6.796" stepSize="0.001"/>
  <ModelVariables>
    <Float64 name="time" valueReference="0" description="Simulation time (the independent variable)" causality="independent" variability="continuous" unit="s"/>
    <Clock name="sample" valueReference="4000" description="The controller&apos;s sample clock: a constant periodic input clock, activated at t_k = t_start + k T (T = sample_period, no shift). FMI 3.0 only (Co-Simulation with Event Mode and Scheduled Execution); without Event Mode the controller samples inside fmi3DoStep" causality="input" variability="discrete" priority="0" intervalVariability="constant" intervalDecimal="0.001" shiftDecimal="0.0" supportsFraction="true" resolution="1000" intervalCounter="1" shiftCounter="0"/>
    <Float64 name="position_measured" valueReference="1000" description="Measured stage position p_meas, sampled at k T" causality="input" variability="discrete" unit="m" start="0.0" clocks="4000"/>
    <Float64 name="reference_position" valueReference="1001" description="Reference position r, sampled at k T" causality="input" variability="discrete" unit="m" start="0.0" clocks="4000"/>
    <Float64 name="reference_velocity" valueReference="1002" description="Reference velocity r&apos;, sampled at k T" causality="input" variability="discrete" unit="m/s" start="0.0" clocks="4000"/>
    <Float64 name="reference_acceleration" valueReference="1003" description="Reference acceleration r&apos;&apos;, sampled at k T" causality="input" variability="discrete" unit="m/s2" start="0.0" clocks="4000"/>
    <Float64 name="current" valueReference="1004" description="Current command u_k after saturation, computed from the inputs at k T and output from (k+1) T" causality="output" variability="discrete" initial="exact" unit="A" start="0.0" clocks="4000"/>
    <Float64 name="tracking_error" valueReference="1005" description="Tracking error e = p_meas - r of the last sample" causality="output" variability="discrete" initial="exact" unit="m" start="0.0" clocks="4000"/>
    <Float64 name="sliding_variable" valueReference="1006" description="Sliding variable of the last sample: SMC s [m/s]; FOSTA and ANN-FSA z [length_unit/s]; 0 for PID" causality="output" variability="discrete" initial="exact" start="0.0" clocks="4000"/>
    <Float64 name="u_eq" valueReference="1007" description="Equivalent-control part of the current (SMC, FOSTA, ANN-FSA) or feedforward part (PID), before saturation" causality="output" variability="discrete" initial="exact" unit="A" start="0.0" clocks="4000"/>
    <Float64 name="u_st" valueReference="1008" description="Switching (SMC) or super-twisting (FOSTA, ANN-FSA) part of the current, before saturation" causality="output" variability="discrete" initial="exact" unit="A" start="0.0" clocks="4000"/>
    <Float64 name="u_nn" valueReference="1009" description="Neural-network compensation -f_hat/B_bar of ANN-FSA, before saturation" causality="output" variability="discrete" initial="exact" unit="A" start="0.0" clocks="4000"/>
    <Float64 name="nn_estimate" valueReference="1010" description="Network estimate f_hat = W^T h(x) of ANN-FSA [length_unit/s2]" causality="output" variability="discrete" initial="exact" start="0.0" clocks="4000"/>
    <Enumeration name="algorithm" valueReference="2000" description="Control law: 1 PID, 2 SMC, 3 FOSTA, 4 ANN_FSA" causality="parameter" variability="fixed" declaredType="Algorithm" min="1" max="4" start="4"/>
    <Float64 name="sample_period" valueReference="1011" description="Sample period T (&gt; 0)" causality="parameter" variability="fixed" unit="s" min="1e-9" max="10.0" start="0.001"/>
    <Float64 name="A_nominal" valueReference="1012" description="Nominal model p&apos;&apos; = A_nominal p&apos; + B_nominal u: A_bar (finite)" causality="parameter" variability="fixed" unit="1/s" min="-1000000.0" max="1000000.0" start="-1.092"/>
    <Float64 name="B_nominal" valueReference="1013" description="Nominal input gain B_bar in SI units (non-zero); FOSTA and ANN-FSA use B_nominal / length_unit" causality="parameter" variability="fixed" unit="m/(s2.A)" min="-1000000.0" max="1000000.0" start="3.9124"/>
    <Float64 name="current_limit" valueReference="1014" description="Output saturation +-current_limit (&gt; 0)" causality="parameter" variability="fixed" unit="A" min="1e-9" max="10000.0" start="3.0"/>
    <Float64 name="length_unit" valueReference="1015" description="Length unit of the FOSTA and ANN-FSA gains: e, e&apos;, z, the fractional term and the network are expressed in multiples of it (0.001: millimetres, as the paper&apos;s gains require)" causality="parameter" variability="fixed" unit="m" min="1e-12" max="1.0" start="0.001"/>
    <Float64 name="pid_crossover_frequency" valueReference="1016" description="PID: crossover frequency f_c, in (0, 1/(2 sample_period)); w_d = w_c/4, w_t = 4 w_c, w_i = w_c/10" causality="parameter" variability="fixed" unit="Hz" min="1e-6" max="1000000.0" start="30.0"/>
    <Boolean name="pid_feedforward" valueReference="3000" description="PID: add the acceleration feedforward (r&apos;&apos; - A_bar r&apos;)/B_bar" causality="parameter" variability="fixed" start="false"/>
    <Float64 name="smc_lambda" valueReference="1017" description="SMC: slope lambda of s = e&apos; + lambda e (&gt; 0), SI" causality="parameter" variability="fixed" unit="1/s" min="1e-9" max="1000000.0" start="175.0"/>
    <Float64 name="smc_gain" valueReference="1018" description="SMC: switching gain K of -(K/B_bar) sat(s/phi), SI" causality="parameter" variability="fixed" unit="m/s2" min="0.0" max="1000000.0" start="1.0"/>
    <Float64 name="smc_boundary_layer" valueReference="1019" description="SMC: boundary-layer width phi (&gt;= 0; 0 gives the sign function), SI" causality="parameter" variability="fixed" unit="m/s" min="0.0" max="1000.0" start="0.0033333333333333335"/>
    <Float64 name="eta" valueReference="1020" description="FOSTA/ANN-FSA: fractional order eta in (0, 1); the sliding variable uses D^(eta-1), the equivalent control D^eta" causality="parameter" variability="fixed" min="0.0" max="1.0" start="0.5"/>
    <Float64 name="sig_exponent" valueReference="1021" description="FOSTA/ANN-FSA: exponent a in (0, 1] of sig^a(e) = sgn(e)|e|^a" causality="parameter" variability="fixed" min="0.0" max="1.0" start="0.5"/>
    <Float64 name="alpha1" valueReference="1022" description="FOSTA/ANN-FSA: gain alpha1 (&gt;= 0) of the fractional term of z = e&apos; + alpha1 D^(eta-1) sig^a(e) + alpha2 e (in length_unit for FOSTA and ANN-FSA)" causality="parameter" variability="fixed" min="0.0" max="1000000000.0" start="0.001"/>
    <Float64 name="alpha2" valueReference="1023" description="FOSTA/ANN-FSA: gain alpha2 (&gt; 0) of the proportional term of z" causality="parameter" variability="fixed" unit="1/s" min="0.0" max="1000000000.0" start="175.0"/>
    <Float64 name="h1" valueReference="1024" description="FOSTA/ANN-FSA: super-twisting gain h1 (&gt; 0) of -h1 |z|^(1/2) sgn(z) (in length_unit for FOSTA and ANN-FSA)" causality="parameter" variability="fixed" min="0.0" max="1000000000.0" start="500.0"/>
    <Float64 name="h2" valueReference="1025" description="FOSTA/ANN-FSA: super-twisting integral gain h2 (&gt; 0) of omega&apos; = -h2 sgn(z)/2; the paper uses 30, Theorem 1 asks for h2 = rho^2 + rho (1 + h1) (see theorem_h2) (in length_unit for FOSTA and ANN-FSA)" causality="parameter" variability="fixed" min="0.0" max="1000000000.0" start="30.0"/>
    <Float64 name="rho" valueReference="1026" description="ANN-FSA: rho (&gt; 0) of the adaptive law and of Theorem 1" causality="parameter" variability="fixed" min="0.0" max="1000000.0" start="0.2"/>
    <Float64 name="gamma" valueReference="1027" description="ANN-FSA: adaptation gain gamma (&gt;= 0; 0 freezes the network at W = 0, giving FOSTA)" causality="parameter" variability="fixed" min="0.0" max="1000000000.0" start="1.0"/>
    <Float64 name="nn_width" valueReference="1028" description="ANN-FSA: width b_j (&gt; 0) of every Gaussian basis function h_j(x) = exp(-||x - c_j||^2 / (2 b_j^2))" causality="parameter" variability="fixed" min="0.0" max="1000000000.0" start="50.0"/>
    <Float64 name="kappa" valueReference="1029" description="ANN-FSA: cap of the discrete adaptation gain: Phi1&apos;(z) &lt;= kappa / (T gamma ||h||^2), in (0, 1]" causality="parameter" variability="fixed" min="0.0" max="1.0" start="0.5"/>
    <Float64 name="nn_input_scale_z" valueReference="1030" description="ANN-FSA: the network input is x = [z * nn_input_scale_z, z&apos; * nn_input_scale_dz] (&gt; 0)" causality="parameter" variability="fixed" min="0.0" max="1000000000.0" start="1.0"/>
    <Float64 name="nn_input_scale_dz" valueReference="1031" description="ANN-FSA: scale of the z&apos; component of the network input (&gt; 0)" causality="parameter" variability="fixed" min="0.0" max="1000000000.0" start="1.0"/>
    <Float64 name="dz_filter_cutoff" valueReference="1032" description="ANN-FSA: cut-off of the first-order low-pass filter on z&apos; (0: no filter)" causality="parameter" variability="fixed" unit="Hz" min="0.0" max="1000000.0" start="0.0"/>
    <Float64 name="w_max" valueReference="1033" description="ANN-FSA: projection radius ||W|| &lt;= w_max (0: no projection)" causality="parameter" variability="fixed" min="0.0" max="1000000000000.0" start="0.0"/>
    <Float64 name="leakage" valueReference="1034" description="ANN-FSA: sigma-leakage W&apos; = ... - leakage W (0: none)" causality="parameter" variability="fixed" unit="1/s" min="0.0" max="1000000.0" start="0.0"/>
    <Float64 name="pid_kp" valueReference="1035" description="PID: proportional gain Kp from |C(j w_c) P(j w_c)| = 1 with the nominal model" causality="calculatedParameter" variability="fixed" initial="calculated" unit="A/m"/>
    <Float64 name="theorem_h2" valueReference="1036" description="ANN-FSA: h2 = rho^2 + rho (1 + h1) that Theorem 1 of the paper requires (100.24 with the paper&apos;s rho, h1)" causality="calculatedParameter" variability="fixed" initial="calculated"/>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="1004" dependencies="4000" dependenciesKind="dependent"/>
    <Output valueReference="1005" dependencies="4000" dependenciesKind="dependent"/>
    <Output valueReference="1006" dependencies="4000" dependenciesKind="dependent"/>
    <Output valueReference="1007" dependencies="4000" dependenciesKind="dependent"/>
    <Output valueReference="1008" dependencies="4000" dependenciesKind="dependent"/>
    <Output valueReference="1009" dependencies="4000" dependenciesKind="dependent"/>
    <Output valueReference="1010" dependencies="4000" dependenciesKind="dependent"/>
    <InitialUnknown valueReference="1035"/>
    <InitialUnknown valueReference="1036"/>
  </ModelStructure>
</fmiModelDescription>

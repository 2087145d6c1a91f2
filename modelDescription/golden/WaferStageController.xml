<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="WaferStageController" guid="{a4e772a9-b4bd-5a23-ad7c-1bb168df29d8}" description="Sampled-data wafer-stage controller: PID, conventional SMC, fractional-order super-twisting (FOSTA) or adaptive neural network + FOSTA (ANN-FSA). Samples its inputs at k T and updates its outputs at (k+1) T (one-sample computational delay, no direct feedthrough)." generationTool="wafer-fmu 0.1.0 (revision REVISION)" variableNamingConvention="flat" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="WaferStageController" needsExecutionTool="false" canHandleVariableCommunicationStepSize="true" canInterpolateInputs="false" maxOutputDerivativeOrder="0" canRunAsynchronuously="false" canBeInstantiatedOnlyOncePerProcess="false" canNotUseMemoryManagementFunctions="true" canGetAndSetFMUstate="true" canSerializeFMUstate="true" providesDirectionalDerivative="false"/>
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
    <SimpleType name="Algorithm" description="Control law of the controller">
      <Enumeration>
        <Item name="PID" value="1" description="Series PID, Tustin-discretised, designed for a crossover frequency"/>
        <Item name="SMC" value="2" description="Conventional sliding-mode control with a boundary layer"/>
        <Item name="FOSTA" value="3" description="Fractional-order super-twisting algorithm"/>
        <Item name="ANN_FSA" value="4" description="Adaptive RBF neural network + fractional-order super-twisting (the paper&apos;s controller)"/>
      </Enumeration>
    </SimpleType>
  </TypeDefinitions>
  <LogCategories>
    <Category name="logStatusError" description="Errors: rejected calls and arguments"/>
    <Category name="logStatusWarning" description="Warnings, e.g. parameters outside a theorem&apos;s conditions"/>
    <Category name="logEvents" description="Lifecycle: instantiation, initialization, reset, termination"/>
    <Category name="logCalls" description="Every FMI call that changes the instance (verbose)"/>
  </LogCategories>
  <DefaultExperiment startTime="0.0" stopTime="6.796" stepSize="0.001"/>
  <ModelVariables>
    <!-- index 1 -->
    <ScalarVariable name="position_measured" valueReference="0" description="Measured stage position p_meas, sampled at k T" causality="input" variability="continuous">
      <Real unit="m" start="0.0"/>
    </ScalarVariable>
    <!-- index 2 -->
    <ScalarVariable name="reference_position" valueReference="1" description="Reference position r, sampled at k T" causality="input" variability="continuous">
      <Real unit="m" start="0.0"/>
    </ScalarVariable>
    <!-- index 3 -->
    <ScalarVariable name="reference_velocity" valueReference="2" description="Reference velocity r&apos;, sampled at k T" causality="input" variability="continuous">
      <Real unit="m/s" start="0.0"/>
    </ScalarVariable>
    <!-- index 4 -->
    <ScalarVariable name="reference_acceleration" valueReference="3" description="Reference acceleration r&apos;&apos;, sampled at k T" causality="input" variability="continuous">
      <Real unit="m/s2" start="0.0"/>
    </ScalarVariable>
    <!-- index 5 -->
    <ScalarVariable name="current" valueReference="4" description="Current command u_k after saturation, computed from the inputs at k T and output from (k+1) T" causality="output" variability="discrete" initial="exact">
      <Real unit="A" start="0.0"/>
    </ScalarVariable>
    <!-- index 6 -->
    <ScalarVariable name="tracking_error" valueReference="5" description="Tracking error e = p_meas - r of the last sample" causality="output" variability="discrete" initial="exact">
      <Real unit="m" start="0.0"/>
    </ScalarVariable>
    <!-- index 7 -->
    <ScalarVariable name="sliding_variable" valueReference="6" description="Sliding variable of the last sample: SMC s [m/s]; FOSTA and ANN-FSA z [length_unit/s]; 0 for PID" causality="output" variability="discrete" initial="exact">
      <Real start="0.0"/>
    </ScalarVariable>
    <!-- index 8 -->
    <ScalarVariable name="u_eq" valueReference="7" description="Equivalent-control part of the current (SMC, FOSTA, ANN-FSA) or feedforward part (PID), before saturation" causality="output" variability="discrete" initial="exact">
      <Real unit="A" start="0.0"/>
    </ScalarVariable>
    <!-- index 9 -->
    <ScalarVariable name="u_st" valueReference="8" description="Switching (SMC) or super-twisting (FOSTA, ANN-FSA) part of the current, before saturation" causality="output" variability="discrete" initial="exact">
      <Real unit="A" start="0.0"/>
    </ScalarVariable>
    <!-- index 10 -->
    <ScalarVariable name="u_nn" valueReference="9" description="Neural-network compensation -f_hat/B_bar of ANN-FSA, before saturation" causality="output" variability="discrete" initial="exact">
      <Real unit="A" start="0.0"/>
    </ScalarVariable>
    <!-- index 11 -->
    <ScalarVariable name="nn_estimate" valueReference="10" description="Network estimate f_hat = W^T h(x) of ANN-FSA [length_unit/s2]" causality="output" variability="discrete" initial="exact">
      <Real start="0.0"/>
    </ScalarVariable>
    <!-- index 12 -->
    <ScalarVariable name="algorithm" valueReference="0" description="Control law: 1 PID, 2 SMC, 3 FOSTA, 4 ANN_FSA" causality="parameter" variability="fixed">
      <Enumeration declaredType="Algorithm" min="1" max="4" start="4"/>
    </ScalarVariable>
    <!-- index 13 -->
    <ScalarVariable name="sample_period" valueReference="11" description="Sample period T (&gt; 0)" causality="parameter" variability="fixed">
      <Real unit="s" min="1e-9" max="10.0" start="0.001"/>
    </ScalarVariable>
    <!-- index 14 -->
    <ScalarVariable name="A_nominal" valueReference="12" description="Nominal model p&apos;&apos; = A_nominal p&apos; + B_nominal u: A_bar (finite)" causality="parameter" variability="fixed">
      <Real unit="1/s" min="-1000000.0" max="1000000.0" start="-1.092"/>
    </ScalarVariable>
    <!-- index 15 -->
    <ScalarVariable name="B_nominal" valueReference="13" description="Nominal input gain B_bar in SI units (non-zero); FOSTA and ANN-FSA use B_nominal / length_unit" causality="parameter" variability="fixed">
      <Real unit="m/(s2.A)" min="-1000000.0" max="1000000.0" start="3.9124"/>
    </ScalarVariable>
    <!-- index 16 -->
    <ScalarVariable name="current_limit" valueReference="14" description="Output saturation +-current_limit (&gt; 0)" causality="parameter" variability="fixed">
      <Real unit="A" min="1e-9" max="10000.0" start="3.0"/>
    </ScalarVariable>
    <!-- index 17 -->
    <ScalarVariable name="length_unit" valueReference="15" description="Length unit of the FOSTA and ANN-FSA gains: e, e&apos;, z, the fractional term and the network are expressed in multiples of it (0.001: millimetres, as the paper&apos;s gains require)" causality="parameter" variability="fixed">
      <Real unit="m" min="1e-12" max="1.0" start="0.001"/>
    </ScalarVariable>
    <!-- index 18 -->
    <ScalarVariable name="pid_crossover_frequency" valueReference="16" description="PID: crossover frequency f_c, in (0, 1/(2 sample_period)); w_d = w_c/4, w_t = 4 w_c, w_i = w_c/10" causality="parameter" variability="fixed">
      <Real unit="Hz" min="1e-6" max="1000000.0" start="30.0"/>
    </ScalarVariable>
    <!-- index 19 -->
    <ScalarVariable name="pid_feedforward" valueReference="0" description="PID: add the acceleration feedforward (r&apos;&apos; - A_bar r&apos;)/B_bar" causality="parameter" variability="fixed">
      <Boolean start="false"/>
    </ScalarVariable>
    <!-- index 20 -->
    <ScalarVariable name="smc_lambda" valueReference="17" description="SMC: slope lambda of s = e&apos; + lambda e (&gt; 0), SI" causality="parameter" variability="fixed">
      <Real unit="1/s" min="1e-9" max="1000000.0" start="175.0"/>
    </ScalarVariable>
    <!-- index 21 -->
    <ScalarVariable name="smc_gain" valueReference="18" description="SMC: switching gain K of -(K/B_bar) sat(s/phi), SI" causality="parameter" variability="fixed">
      <Real unit="m/s2" min="0.0" max="1000000.0" start="1.0"/>
    </ScalarVariable>
    <!-- index 22 -->
    <ScalarVariable name="smc_boundary_layer" valueReference="19" description="SMC: boundary-layer width phi (&gt;= 0; 0 gives the sign function), SI" causality="parameter" variability="fixed">
      <Real unit="m/s" min="0.0" max="1000.0" start="0.0033333333333333335"/>
    </ScalarVariable>
    <!-- index 23 -->
    <ScalarVariable name="eta" valueReference="20" description="FOSTA/ANN-FSA: fractional order eta in (0, 1); the sliding variable uses D^(eta-1), the equivalent control D^eta" causality="parameter" variability="fixed">
      <Real min="0.0" max="1.0" start="0.5"/>
    </ScalarVariable>
    <!-- index 24 -->
    <ScalarVariable name="sig_exponent" valueReference="21" description="FOSTA/ANN-FSA: exponent a in (0, 1] of sig^a(e) = sgn(e)|e|^a" causality="parameter" variability="fixed">
      <Real min="0.0" max="1.0" start="0.5"/>
    </ScalarVariable>
    <!-- index 25 -->
    <ScalarVariable name="alpha1" valueReference="22" description="FOSTA/ANN-FSA: gain alpha1 (&gt;= 0) of the fractional term of z = e&apos; + alpha1 D^(eta-1) sig^a(e) + alpha2 e (in length_unit for FOSTA and ANN-FSA)" causality="parameter" variability="fixed">
      <Real min="0.0" max="1000000000.0" start="0.001"/>
    </ScalarVariable>
    <!-- index 26 -->
    <ScalarVariable name="alpha2" valueReference="23" description="FOSTA/ANN-FSA: gain alpha2 (&gt; 0) of the proportional term of z" causality="parameter" variability="fixed">
      <Real unit="1/s" min="0.0" max="1000000000.0" start="175.0"/>
    </ScalarVariable>
    <!-- index 27 -->
    <ScalarVariable name="h1" valueReference="24" description="FOSTA/ANN-FSA: super-twisting gain h1 (&gt; 0) of -h1 |z|^(1/2) sgn(z) (in length_unit for FOSTA and ANN-FSA)" causality="parameter" variability="fixed">
      <Real min="0.0" max="1000000000.0" start="500.0"/>
    </ScalarVariable>
    <!-- index 28 -->
    <ScalarVariable name="h2" valueReference="25" description="FOSTA/ANN-FSA: super-twisting integral gain h2 (&gt; 0) of omega&apos; = -h2 sgn(z)/2; the paper uses 30, Theorem 1 asks for h2 = rho^2 + rho (1 + h1) (see theorem_h2) (in length_unit for FOSTA and ANN-FSA)" causality="parameter" variability="fixed">
      <Real min="0.0" max="1000000000.0" start="30.0"/>
    </ScalarVariable>
    <!-- index 29 -->
    <ScalarVariable name="rho" valueReference="26" description="ANN-FSA: rho (&gt; 0) of the adaptive law and of Theorem 1" causality="parameter" variability="fixed">
      <Real min="0.0" max="1000000.0" start="0.2"/>
    </ScalarVariable>
    <!-- index 30 -->
    <ScalarVariable name="gamma" valueReference="27" description="ANN-FSA: adaptation gain gamma (&gt;= 0; 0 freezes the network at W = 0, giving FOSTA)" causality="parameter" variability="fixed">
      <Real min="0.0" max="1000000000.0" start="1.0"/>
    </ScalarVariable>
    <!-- index 31 -->
    <ScalarVariable name="nn_width" valueReference="28" description="ANN-FSA: width b_j (&gt; 0) of every Gaussian basis function h_j(x) = exp(-||x - c_j||^2 / (2 b_j^2))" causality="parameter" variability="fixed">
      <Real min="0.0" max="1000000000.0" start="50.0"/>
    </ScalarVariable>
    <!-- index 32 -->
    <ScalarVariable name="kappa" valueReference="29" description="ANN-FSA: cap of the discrete adaptation gain: Phi1&apos;(z) &lt;= kappa / (T gamma ||h||^2), in (0, 1]" causality="parameter" variability="fixed">
      <Real min="0.0" max="1.0" start="0.5"/>
    </ScalarVariable>
    <!-- index 33 -->
    <ScalarVariable name="nn_input_scale_z" valueReference="30" description="ANN-FSA: the network input is x = [z * nn_input_scale_z, z&apos; * nn_input_scale_dz] (&gt; 0)" causality="parameter" variability="fixed">
      <Real min="0.0" max="1000000000.0" start="1.0"/>
    </ScalarVariable>
    <!-- index 34 -->
    <ScalarVariable name="nn_input_scale_dz" valueReference="31" description="ANN-FSA: scale of the z&apos; component of the network input (&gt; 0)" causality="parameter" variability="fixed">
      <Real min="0.0" max="1000000000.0" start="1.0"/>
    </ScalarVariable>
    <!-- index 35 -->
    <ScalarVariable name="dz_filter_cutoff" valueReference="32" description="ANN-FSA: cut-off of the first-order low-pass filter on z&apos; (0: no filter)" causality="parameter" variability="fixed">
      <Real unit="Hz" min="0.0" max="1000000.0" start="0.0"/>
    </ScalarVariable>
    <!-- index 36 -->
    <ScalarVariable name="w_max" valueReference="33" description="ANN-FSA: projection radius ||W|| &lt;= w_max (0: no projection)" causality="parameter" variability="fixed">
      <Real min="0.0" max="1000000000000.0" start="0.0"/>
    </ScalarVariable>
    <!-- index 37 -->
    <ScalarVariable name="leakage" valueReference="34" description="ANN-FSA: sigma-leakage W&apos; = ... - leakage W (0: none)" causality="parameter" variability="fixed">
      <Real unit="1/s" min="0.0" max="1000000.0" start="0.0"/>
    </ScalarVariable>
    <!-- index 38 -->
    <ScalarVariable name="pid_kp" valueReference="35" description="PID: proportional gain Kp from |C(j w_c) P(j w_c)| = 1 with the nominal model" causality="calculatedParameter" variability="fixed" initial="calculated">
      <Real unit="A/m"/>
    </ScalarVariable>
    <!-- index 39 -->
    <ScalarVariable name="theorem_h2" valueReference="36" description="ANN-FSA: h2 = rho^2 + rho (1 + h1) that Theorem 1 of the paper requires (100.24 with the paper&apos;s rho, h1)" causality="calculatedParameter" variability="fixed" initial="calculated">
      <Real/>
    </ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="5" dependencies=""/>
      <Unknown index="6" dependencies=""/>
      <Unknown index="7" dependencies=""/>
      <Unknown index="8" dependencies=""/>
      <Unknown index="9" dependencies=""/>
      <Unknown index="10" dependencies=""/>
      <Unknown index="11" dependencies=""/>
    </Outputs>
    <InitialUnknowns>
      <Unknown index="38"/>
      <Unknown index="39"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>

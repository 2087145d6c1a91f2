<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="WaferStagePlant" guid="{23266b88-3297-5ce4-b103-4171b0f7c077}" description="PMLSM wafer stage: M p&apos;&apos; = Ke sat(i) - Kv p&apos; - Fc tanh(p&apos;/v_c) - F_ripple - F_cable + M d_ext(t) + F_ext, with a quantised, seeded noisy position sensor; Dormand-Prince 5(4) with error control (or fixed-step RK4) inside each communication step, landing on it exactly" generationTool="wafer-fmu 0.1.0 (revision REVISION)" variableNamingConvention="flat" numberOfEventIndicators="0">
  <ModelExchange modelIdentifier="WaferStagePlant" needsExecutionTool="false" completedIntegratorStepNotNeeded="true" canBeInstantiatedOnlyOncePerProcess="false" canNotUseMemoryManagementFunctions="true" canGetAndSetFMUstate="true" canSerializeFMUstate="true" providesDirectionalDerivative="true"/>
  <CoSimulation modelIdentifier="WaferStagePlant" needsExecutionTool="false" canHandleVariableCommunicationStepSize="true" canInterpolateInputs="false" maxOutputDerivativeOrder="0" canRunAsynchronuously="false" canBeInstantiatedOnlyOncePerProcess="false" canNotUseMemoryManagementFunctions="true" canGetAndSetFMUstate="true" canSerializeFMUstate="true" providesDirectionalDerivative="true"/>
  <UnitDefinitions>
    <Unit name="A"><BaseUnit A="1"/></Unit>
    <Unit name="Hz"><BaseUnit s="-1"/></Unit>
    <Unit name="N"><BaseUnit kg="1" m="1" s="-2"/></Unit>
    <Unit name="N.s/m"><BaseUnit kg="1" s="-1"/></Unit>
    <Unit name="N/A"><BaseUnit A="-1" kg="1" m="1" s="-2"/></Unit>
    <Unit name="N/m"><BaseUnit kg="1" s="-2"/></Unit>
    <Unit name="kg"><BaseUnit kg="1"/></Unit>
    <Unit name="m"><BaseUnit m="1"/></Unit>
    <Unit name="m/s"><BaseUnit m="1" s="-1"/></Unit>
    <Unit name="m/s2"><BaseUnit m="1" s="-2"/></Unit>
    <Unit name="s"><BaseUnit s="1"/></Unit>
  </UnitDefinitions>
  <TypeDefinitions>
    <SimpleType name="Integrator" description="Integrator of the plant inside a communication step">
      <Enumeration>
        <Item name="RK4" value="1" description="Classical Runge-Kutta with fixed substeps integrator_step (the plant&apos;s first integrator, for comparison)"/>
        <Item name="DOPRI5" value="2" description="Dormand-Prince 5(4) embedded pair with error control to integrator_tolerance, landing exactly on every communication point"/>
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
    <ScalarVariable name="current" valueReference="0" description="Coil current command i (saturated to +-current_limit)" causality="input" variability="continuous">
      <Real unit="A" start="0.0"/>
    </ScalarVariable>
    <!-- index 2 -->
    <ScalarVariable name="external_force" valueReference="1" description="Additional external force F_ext on the stage" causality="input" variability="continuous">
      <Real unit="N" start="0.0"/>
    </ScalarVariable>
    <!-- index 3 -->
    <ScalarVariable name="position_measured" valueReference="2" description="Interferometer reading y = quantize(p(t_k) + n_k, q) of the latest sensor sample t_k = t_0 + k sensor_period &lt;= t, held until the next; n_k ~ N(0, sensor_noise^2) drawn per sample from noise_seed" causality="output" variability="discrete" initial="calculated">
      <Real unit="m"/>
    </ScalarVariable>
    <!-- index 4 -->
    <ScalarVariable name="position" valueReference="3" description="True stage position p" causality="output" variability="continuous" initial="calculated">
      <Real unit="m" nominal="0.001"/>
    </ScalarVariable>
    <!-- index 5 -->
    <ScalarVariable name="velocity" valueReference="4" description="True stage velocity p&apos;" causality="output" variability="continuous" initial="calculated">
      <Real unit="m/s" derivative="4" nominal="0.1"/>
    </ScalarVariable>
    <!-- index 6 -->
    <ScalarVariable name="applied_current" valueReference="5" description="Current after amplifier saturation, clamp(i, -current_limit, current_limit)" causality="output" variability="continuous" initial="calculated">
      <Real unit="A"/>
    </ScalarVariable>
    <!-- index 7 -->
    <ScalarVariable name="mass" valueReference="6" description="Moving mass M" causality="parameter" variability="fixed">
      <Real unit="kg" min="0.001" max="10000.0" start="10.0"/>
    </ScalarVariable>
    <!-- index 8 -->
    <ScalarVariable name="force_constant" valueReference="7" description="True force constant Ke (= B_bar (1 + delta_B) M with delta_B = -0.15)" causality="parameter" variability="fixed">
      <Real unit="N/A" min="1e-6" max="1000000.0" start="33.2554"/>
    </ScalarVariable>
    <!-- index 9 -->
    <ScalarVariable name="viscous_friction" valueReference="8" description="True viscous friction Kv (= -A_bar (1 + delta_A) M with delta_A = +0.30)" causality="parameter" variability="fixed">
      <Real unit="N.s/m" min="-1000000.0" max="1000000.0" start="14.196"/>
    </ScalarVariable>
    <!-- index 10 -->
    <ScalarVariable name="coulomb_friction" valueReference="9" description="Coulomb friction level Fc (smoothed by tanh(p&apos;/coulomb_velocity))" causality="parameter" variability="fixed">
      <Real unit="N" min="0.0" max="10000.0" start="0.2"/>
    </ScalarVariable>
    <!-- index 11 -->
    <ScalarVariable name="coulomb_velocity" valueReference="10" description="Velocity scale v_c of the smoothed Coulomb friction" causality="parameter" variability="fixed">
      <Real unit="m/s" min="1e-12" max="1.0" start="0.0001"/>
    </ScalarVariable>
    <!-- index 12 -->
    <ScalarVariable name="cogging_force" valueReference="11" description="Cogging amplitude F_cog of F_ripple = F_cog sin(2 pi p/tau) + k_r Ke i sin(4 pi p/tau + 0.7)" causality="parameter" variability="fixed">
      <Real unit="N" min="0.0" max="10000.0" start="0.5"/>
    </ScalarVariable>
    <!-- index 13 -->
    <ScalarVariable name="ripple_factor" valueReference="12" description="Relative force ripple k_r" causality="parameter" variability="fixed">
      <Real min="0.0" max="1.0" start="0.02"/>
    </ScalarVariable>
    <!-- index 14 -->
    <ScalarVariable name="magnet_pitch" valueReference="13" description="Magnet pitch tau" causality="parameter" variability="fixed">
      <Real unit="m" min="1e-6" max="10.0" start="0.024"/>
    </ScalarVariable>
    <!-- index 15 -->
    <ScalarVariable name="cable_force" valueReference="14" description="Cable-slab force offset F_0 of F_cable = F_0 + k_c p" causality="parameter" variability="fixed">
      <Real unit="N" min="-10000.0" max="10000.0" start="1.0"/>
    </ScalarVariable>
    <!-- index 16 -->
    <ScalarVariable name="cable_stiffness" valueReference="15" description="Cable-slab stiffness k_c" causality="parameter" variability="fixed">
      <Real unit="N/m" min="-1000000.0" max="1000000.0" start="50.0"/>
    </ScalarVariable>
    <!-- index 17 -->
    <ScalarVariable name="disturbance_amplitude" valueReference="16" description="Amplitude a_d of the external disturbance d_ext = a_d sin(2 pi f_d t), as an acceleration (Case 1: 0, Case 2: 0.03)" causality="parameter" variability="tunable">
      <Real unit="m/s2" min="-1000.0" max="1000.0" start="0.0"/>
    </ScalarVariable>
    <!-- index 18 -->
    <ScalarVariable name="disturbance_frequency" valueReference="17" description="Frequency f_d of the external disturbance" causality="parameter" variability="tunable">
      <Real unit="Hz" min="0.0" max="10000.0" start="1.0"/>
    </ScalarVariable>
    <!-- index 19 -->
    <ScalarVariable name="current_limit" valueReference="18" description="Amplifier saturation i_max" causality="parameter" variability="fixed">
      <Real unit="A" min="1e-6" max="10000.0" start="3.0"/>
    </ScalarVariable>
    <!-- index 20 -->
    <ScalarVariable name="sensor_resolution" valueReference="19" description="Quantisation step q of the position sensor (0: no quantisation)" causality="parameter" variability="fixed">
      <Real unit="m" min="0.0" max="0.01" start="1e-9"/>
    </ScalarVariable>
    <!-- index 21 -->
    <ScalarVariable name="sensor_noise" valueReference="20" description="Standard deviation sigma of the Gaussian sensor noise (0: no noise)" causality="parameter" variability="fixed">
      <Real unit="m" min="0.0" max="0.01" start="1e-9"/>
    </ScalarVariable>
    <!-- index 22 -->
    <ScalarVariable name="noise_seed" valueReference="0" description="Seed of the sensor noise; the noise of sensor sample k depends only on (noise_seed, k)" causality="parameter" variability="fixed">
      <Integer min="0" max="2147483647" start="1"/>
    </ScalarVariable>
    <!-- index 23 -->
    <ScalarVariable name="sensor_period" valueReference="21" description="Sensor sample period T_s: the sensor samples the position at t_0 + k T_s (time events in Model Exchange) and holds it until the next sample; sample k carries the noise of k = floor(t_k / T_s)" causality="parameter" variability="fixed">
      <Real unit="s" min="1e-9" max="10.0" start="0.001"/>
    </ScalarVariable>
    <!-- index 24 -->
    <ScalarVariable name="integrator" valueReference="1" description="Integrator: DOPRI5 (2, default: adaptive steps, position within 1e-11 m of a reference over the scan) or RK4 (1: fixed substeps integrator_step)" causality="parameter" variability="fixed">
      <Enumeration declaredType="Integrator" min="1" max="2" start="2"/>
    </ScalarVariable>
    <!-- index 25 -->
    <ScalarVariable name="integrator_step" valueReference="22" description="Time grid h_s: communication points within 1e-6 h_s of t_0 + j h_s snap to it (results independent of the master&apos;s rounding of t). RK4: the fixed substep (the last one of a communication step shortened to reach it). DOPRI5: steps are at least h_s / 100" causality="parameter" variability="fixed">
      <Real unit="s" min="1e-9" max="1.0" start="0.0001"/>
    </ScalarVariable>
    <!-- index 26 -->
    <ScalarVariable name="integrator_tolerance" valueReference="23" description="DOPRI5: a step is accepted when its embedded error estimate max(|dp|, |dv| * 1 s) is at most this (ignored by RK4)" causality="parameter" variability="fixed">
      <Real unit="m" min="1e-18" max="1.0" start="1e-13"/>
    </ScalarVariable>
    <!-- index 27 -->
    <ScalarVariable name="initial_position" valueReference="24" description="Position p at the start time" causality="parameter" variability="fixed">
      <Real unit="m" min="-10.0" max="10.0" start="0.0"/>
    </ScalarVariable>
    <!-- index 28 -->
    <ScalarVariable name="initial_velocity" valueReference="25" description="Velocity p&apos; at the start time" causality="parameter" variability="fixed">
      <Real unit="m/s" min="-100.0" max="100.0" start="0.0"/>
    </ScalarVariable>
    <!-- index 29 -->
    <ScalarVariable name="acceleration" valueReference="26" description="Stage acceleration p&apos;&apos; with the current inputs: the derivative of velocity (Model Exchange)" causality="local" variability="continuous" initial="calculated">
      <Real unit="m/s2" derivative="5"/>
    </ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="3" dependencies="4" dependenciesKind="dependent"/>
      <Unknown index="4" dependencies="4" dependenciesKind="constant"/>
      <Unknown index="5" dependencies="5" dependenciesKind="constant"/>
      <Unknown index="6" dependencies="1" dependenciesKind="dependent"/>
    </Outputs>
    <Derivatives>
      <Unknown index="5" dependencies="5" dependenciesKind="constant"/>
      <Unknown index="29" dependencies="1 2 4 5" dependenciesKind="dependent fixed dependent dependent"/>
    </Derivatives>
    <InitialUnknowns>
      <Unknown index="3"/>
      <Unknown index="4"/>
      <Unknown index="5"/>
      <Unknown index="6"/>
      <Unknown index="29"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>

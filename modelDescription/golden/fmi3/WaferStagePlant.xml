<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="WaferStagePlant" instantiationToken="{23266b88-3297-5ce4-b103-4171b0f7c077}" description="PMLSM wafer stage: M p&apos;&apos; = Ke sat(i) - Kv p&apos; - Fc tanh(p&apos;/v_c) - F_ripple - F_cable + M d_ext(t) + F_ext, with a quantised, seeded noisy position sensor; Dormand-Prince 5(4) with error control (or fixed-step RK4) inside each communication step, landing on it exactly" generationTool="wafer-fmu 0.1.0 (revision REVISION)" variableNamingConvention="flat">
  <ModelExchange modelIdentifier="WaferStagePlant" needsExecutionTool="false" canBeInstantiatedOnlyOncePerProcess="false" canGetAndSetFMUState="true" canSerializeFMUState="true" providesDirectionalDerivatives="true" providesAdjointDerivatives="true" providesPerElementDependencies="false" needsCompletedIntegratorStep="false" providesEvaluateDiscreteStates="false"/>
  <CoSimulation modelIdentifier="WaferStagePlant" needsExecutionTool="false" canBeInstantiatedOnlyOncePerProcess="false" canGetAndSetFMUState="true" canSerializeFMUState="true" providesDirectionalDerivatives="true" providesAdjointDerivatives="true" providesPerElementDependencies="false" canHandleVariableCommunicationStepSize="true" maxOutputDerivativeOrder="0" providesIntermediateUpdate="false" mightReturnEarlyFromDoStep="false" canReturnEarlyAfterIntermediateUpdate="false" hasEventMode="false" providesEvaluateDiscreteStates="false"/>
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
    <EnumerationType name="Integrator" description="Integrator of the plant inside a communication step">
      <Item name="RK4" value="1" description="Classical Runge-Kutta with fixed substeps integrator_step (the plant&apos;s first integrator, for comparison)"/>
      <Item name="DOPRI5" value="2" description="Dormand-Prince 5(4) embedded pair with error control to integrator_tolerance, landing exactly on every communication point"/>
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
    <Float64 name="current" valueReference="1000" description="Coil current command i (saturated to +-current_limit)" causality="input" variability="continuous" unit="A" start="0.0"/>
    <Float64 name="external_force" valueReference="1001" description="Additional external force F_ext on the stage" causality="input" variability="continuous" unit="N" start="0.0"/>
    <Float64 name="position_measured" valueReference="1002" description="Interferometer reading y = quantize(p(t_k) + n_k, q) of the latest sensor sample t_k = t_0 + k sensor_period &lt;= t, held until the next; n_k ~ N(0, sensor_noise^2) drawn per sample from noise_seed" causality="output" variability="discrete" initial="calculated" unit="m"/>
    <Float64 name="position" valueReference="1003" description="True stage position p" causality="output" variability="continuous" initial="calculated" unit="m" nominal="0.001"/>
    <Float64 name="velocity" valueReference="1004" description="True stage velocity p&apos;" causality="output" variability="continuous" initial="calculated" unit="m/s" derivative="1003" nominal="0.1"/>
    <Float64 name="applied_current" valueReference="1005" description="Current after amplifier saturation, clamp(i, -current_limit, current_limit)" causality="output" variability="continuous" initial="calculated" unit="A"/>
    <Float64 name="mass" valueReference="1006" description="Moving mass M" causality="parameter" variability="fixed" unit="kg" min="0.001" max="10000.0" start="10.0"/>
    <Float64 name="force_constant" valueReference="1007" description="True force constant Ke (= B_bar (1 + delta_B) M with delta_B = -0.15)" causality="parameter" variability="fixed" unit="N/A" min="1e-6" max="1000000.0" start="33.2554"/>
    <Float64 name="viscous_friction" valueReference="1008" description="True viscous friction Kv (= -A_bar (1 + delta_A) M with delta_A = +0.30)" causality="parameter" variability="fixed" unit="N.s/m" min="-1000000.0" max="1000000.0" start="14.196"/>
    <Float64 name="coulomb_friction" valueReference="1009" description="Coulomb friction level Fc (smoothed by tanh(p&apos;/coulomb_velocity))" causality="parameter" variability="fixed" unit="N" min="0.0" max="10000.0" start="0.2"/>
    <Float64 name="coulomb_velocity" valueReference="1010" description="Velocity scale v_c of the smoothed Coulomb friction" causality="parameter" variability="fixed" unit="m/s" min="1e-12" max="1.0" start="0.0001"/>
    <Float64 name="cogging_force" valueReference="1011" description="Cogging amplitude F_cog of F_ripple = F_cog sin(2 pi p/tau) + k_r Ke i sin(4 pi p/tau + 0.7)" causality="parameter" variability="fixed" unit="N" min="0.0" max="10000.0" start="0.5"/>
    <Float64 name="ripple_factor" valueReference="1012" description="Relative force ripple k_r" causality="parameter" variability="fixed" min="0.0" max="1.0" start="0.02"/>
    <Float64 name="magnet_pitch" valueReference="1013" description="Magnet pitch tau" causality="parameter" variability="fixed" unit="m" min="1e-6" max="10.0" start="0.024"/>
    <Float64 name="cable_force" valueReference="1014" description="Cable-slab force offset F_0 of F_cable = F_0 + k_c p" causality="parameter" variability="fixed" unit="N" min="-10000.0" max="10000.0" start="1.0"/>
    <Float64 name="cable_stiffness" valueReference="1015" description="Cable-slab stiffness k_c" causality="parameter" variability="fixed" unit="N/m" min="-1000000.0" max="1000000.0" start="50.0"/>
    <Float64 name="disturbance_amplitude" valueReference="1016" description="Amplitude a_d of the external disturbance d_ext = a_d sin(2 pi f_d t), as an acceleration (Case 1: 0, Case 2: 0.03)" causality="parameter" variability="tunable" unit="m/s2" min="-1000.0" max="1000.0" start="0.0"/>
    <Float64 name="disturbance_frequency" valueReference="1017" description="Frequency f_d of the external disturbance" causality="parameter" variability="tunable" unit="Hz" min="0.0" max="10000.0" start="1.0"/>
    <Float64 name="current_limit" valueReference="1018" description="Amplifier saturation i_max" causality="parameter" variability="fixed" unit="A" min="1e-6" max="10000.0" start="3.0"/>
    <Float64 name="sensor_resolution" valueReference="1019" description="Quantisation step q of the position sensor (0: no quantisation)" causality="parameter" variability="fixed" unit="m" min="0.0" max="0.01" start="1e-9"/>
    <Float64 name="sensor_noise" valueReference="1020" description="Standard deviation sigma of the Gaussian sensor noise (0: no noise)" causality="parameter" variability="fixed" unit="m" min="0.0" max="0.01" start="1e-9"/>
    <Int32 name="noise_seed" valueReference="2000" description="Seed of the sensor noise; the noise of sensor sample k depends only on (noise_seed, k)" causality="parameter" variability="fixed" min="0" max="2147483647" start="1"/>
    <Float64 name="sensor_period" valueReference="1021" description="Sensor sample period T_s: the sensor samples the position at t_0 + k T_s (time events in Model Exchange) and holds it until the next sample; sample k carries the noise of k = floor(t_k / T_s)" causality="parameter" variability="fixed" unit="s" min="1e-9" max="10.0" start="0.001"/>
    <Enumeration name="integrator" valueReference="2001" description="Integrator: DOPRI5 (2, default: adaptive steps, position within 1e-11 m of a reference over the scan) or RK4 (1: fixed substeps integrator_step)" causality="parameter" variability="fixed" declaredType="Integrator" min="1" max="2" start="2"/>
    <Float64 name="integrator_step" valueReference="1022" description="Time grid h_s: communication points within 1e-6 h_s of t_0 + j h_s snap to it (results independent of the master&apos;s rounding of t). RK4: the fixed substep (the last one of a communication step shortened to reach it). DOPRI5: steps are at least h_s / 100" causality="parameter" variability="fixed" unit="s" min="1e-9" max="1.0" start="0.0001"/>
    <Float64 name="integrator_tolerance" valueReference="1023" description="DOPRI5: a step is accepted when its embedded error estimate max(|dp|, |dv| * 1 s) is at most this (ignored by RK4)" causality="parameter" variability="fixed" unit="m" min="1e-18" max="1.0" start="1e-13"/>
    <Float64 name="initial_position" valueReference="1024" description="Position p at the start time" causality="parameter" variability="fixed" unit="m" min="-10.0" max="10.0" start="0.0"/>
    <Float64 name="initial_velocity" valueReference="1025" description="Velocity p&apos; at the start time" causality="parameter" variability="fixed" unit="m/s" min="-100.0" max="100.0" start="0.0"/>
    <Float64 name="acceleration" valueReference="1026" description="Stage acceleration p&apos;&apos; with the current inputs: the derivative of velocity (Model Exchange)" causality="local" variability="continuous" initial="calculated" unit="m/s2" derivative="1004"/>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="1002" dependencies="1003" dependenciesKind="dependent"/>
    <Output valueReference="1003" dependencies="1003" dependenciesKind="constant"/>
    <Output valueReference="1004" dependencies="1004" dependenciesKind="constant"/>
    <Output valueReference="1005" dependencies="1000" dependenciesKind="dependent"/>
    <ContinuousStateDerivative valueReference="1004" dependencies="1004" dependenciesKind="constant"/>
    <ContinuousStateDerivative valueReference="1026" dependencies="0 1000 1001 1003 1004" dependenciesKind="dependent dependent fixed dependent dependent"/>
    <InitialUnknown valueReference="1002"/>
    <InitialUnknown valueReference="1003"/>
    <InitialUnknown valueReference="1004"/>
    <InitialUnknown valueReference="1005"/>
    <InitialUnknown valueReference="1026"/>
  </ModelStructure>
</fmiModelDescription>

<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="WaferStageTestbed" instantiationToken="{86ad028c-cfeb-55a6-aec9-7735a94f0a01}" description="Closed loop ScanTrajectory -&gt; WaferStageController &lt;-&gt; WaferStagePlant inside one FMU, exchanged every `step` seconds exactly as the native master does (Jacobi), with running tracking metrics; one doStep may span the whole scan" generationTool="wafer-fmu 0.1.0 (revision REVISION)" variableNamingConvention="flat">
  <CoSimulation modelIdentifier="WaferStageTestbed" needsExecutionTool="false" canBeInstantiatedOnlyOncePerProcess="false" canGetAndSetFMUState="true" canSerializeFMUState="true" providesDirectionalDerivatives="false" providesAdjointDerivatives="false" providesPerElementDependencies="false" canHandleVariableCommunicationStepSize="true" maxOutputDerivativeOrder="0" providesIntermediateUpdate="false" mightReturnEarlyFromDoStep="false" canReturnEarlyAfterIntermediateUpdate="false" hasEventMode="false" providesEvaluateDiscreteStates="false"/>
  <UnitDefinitions>
    <Unit name="1/s"><BaseUnit s="-1"/></Unit>
    <Unit name="A"><BaseUnit A="1"/></Unit>
    <Unit name="A/m"><BaseUnit A="1" m="-1"/></Unit>
    <Unit name="Hz"><BaseUnit s="-1"/></Unit>
    <Unit name="N"><BaseUnit kg="1" m="1" s="-2"/></Unit>
    <Unit name="N.s/m"><BaseUnit kg="1" s="-1"/></Unit>
    <Unit name="N/A"><BaseUnit A="-1" kg="1" m="1" s="-2"/></Unit>
    <Unit name="N/m"><BaseUnit kg="1" s="-2"/></Unit>
    <Unit name="kg"><BaseUnit kg="1"/></Unit>
    <Unit name="m"><BaseUnit m="1"/></Unit>
    <Unit name="m/(s2.A)"><BaseUnit A="-1" m="1" s="-2"/></Unit>
    <Unit name="m/s"><BaseUnit m="1" s="-1"/></Unit>
    <Unit name="m/s2"><BaseUnit m="1" s="-2"/></Unit>
    <Unit name="m/s3"><BaseUnit m="1" s="-3"/></Unit>
    <Unit name="s"><BaseUnit s="1"/></Unit>
  </UnitDefinitions>
  <TypeDefinitions>
    <EnumerationType name="Integrator" description="Integrator of the plant inside a communication step">
      <Item name="RK4" value="1" description="Classical Runge-Kutta with fixed substeps integrator_step (the plant&apos;s first integrator, for comparison)"/>
      <Item name="DOPRI5" value="2" description="Dormand-Prince 5(4) embedded pair with error control to integrator_tolerance, landing exactly on every communication point"/>
    </EnumerationType>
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
    <Float64 name="step" valueReference="1000" description="Internal communication step h of the loop; a doStep must span a whole number of them" causality="parameter" variability="fixed" unit="s" min="1e-6" max="1.0" start="0.001"/>
    <Float64 name="divergence_limit" valueReference="1001" description="A tracking error beyond this marks the loop as diverged: the simulation stops there, `diverged` becomes true and doStep returns fmi2Warning" causality="parameter" variability="fixed" unit="m" min="1e-9" max="1000.0" start="0.001"/>
    <Float64 name="reference_position" valueReference="1002" description="Reference position r at the last internal point" causality="output" variability="discrete" initial="calculated" unit="m"/>
    <Float64 name="position_measured" valueReference="1003" description="Measured stage position y at the last internal point" causality="output" variability="discrete" initial="calculated" unit="m"/>
    <Float64 name="position" valueReference="1004" description="True stage position p at the last internal point" causality="output" variability="discrete" initial="calculated" unit="m"/>
    <Float64 name="tracking_error" valueReference="1005" description="Tracking error y - r at the last internal point" causality="output" variability="discrete" initial="calculated" unit="m"/>
    <Float64 name="current" valueReference="1006" description="Controller output at the last internal point" causality="output" variability="discrete" initial="calculated" unit="A"/>
    <Float64 name="rms_error" valueReference="1007" description="RMS of the tracking error over every internal point so far (t = 0 included); final at the stop time" causality="output" variability="discrete" initial="calculated" unit="m"/>
    <Float64 name="peak_error" valueReference="1008" description="Largest |tracking error| over every internal point so far" causality="output" variability="discrete" initial="calculated" unit="m"/>
    <Float64 name="current_rms" valueReference="1009" description="RMS of the controller output over every internal point so far" causality="output" variability="discrete" initial="calculated" unit="A"/>
    <Boolean name="diverged" valueReference="3000" description="True once |tracking_error| exceeded divergence_limit or a component failed; the loop then stops, the metrics keep their last values and doStep returns fmi2Warning" causality="output" variability="discrete" initial="calculated"/>
    <Float64 name="trajectory.scan_length" valueReference="1010" description="ScanTrajectory: Stroke L of the scan 0 -&gt; L -&gt; 0" causality="parameter" variability="fixed" unit="m" min="1e-6" max="10.0" start="0.04"/>
    <Float64 name="trajectory.scan_velocity" valueReference="1011" description="ScanTrajectory: Constant scan velocity (peak velocity of each move); must be reachable within the stroke" causality="parameter" variability="fixed" unit="m/s" min="1e-6" max="10.0" start="0.032"/>
    <Float64 name="trajectory.max_acceleration" valueReference="1012" description="ScanTrajectory: Acceleration limit of the profile" causality="parameter" variability="fixed" unit="m/s2" min="1e-6" max="1000.0" start="0.5"/>
    <Float64 name="trajectory.max_jerk" valueReference="1013" description="ScanTrajectory: Jerk limit of the profile" causality="parameter" variability="fixed" unit="m/s3" min="1e-6" max="1000000.0" start="50.0"/>
    <Float64 name="trajectory.dwell_time" valueReference="1014" description="ScanTrajectory: Standstill before each move and at the end of the scan" causality="parameter" variability="fixed" unit="s" min="0.0" max="1000.0" start="0.3"/>
    <Int32 name="trajectory.cycles" valueReference="2000" description="ScanTrajectory: Number of back-and-forth cycles" causality="parameter" variability="fixed" min="1" max="100000" start="2"/>
    <Float64 name="trajectory.duration" valueReference="1015" description="ScanTrajectory: Total scan time: cycles (2 dwell + 2 move) + dwell (6.796 s with the defaults)" causality="calculatedParameter" variability="fixed" initial="calculated" unit="s"/>
    <Float64 name="trajectory.move_time" valueReference="1016" description="ScanTrajectory: Duration of one move 0 -&gt; L (1.324 s with the defaults)" causality="calculatedParameter" variability="fixed" initial="calculated" unit="s"/>
    <Float64 name="trajectory.sample_period" valueReference="1017" description="ScanTrajectory: Grid t_0 + k T of the reference&apos;s samples: a communication point within 1e-6 T of a grid instant is evaluated at exactly that instant, so a master&apos;s rounding of time changes no value; other points are evaluated where they are" causality="parameter" variability="fixed" unit="s" min="1e-9" max="1000.0" start="0.001"/>
    <Float64 name="plant.mass" valueReference="1018" description="WaferStagePlant: Moving mass M" causality="parameter" variability="fixed" unit="kg" min="0.001" max="10000.0" start="10.0"/>
    <Float64 name="plant.force_constant" valueReference="1019" description="WaferStagePlant: True force constant Ke (= B_bar (1 + delta_B) M with delta_B = -0.15)" causality="parameter" variability="fixed" unit="N/A" min="1e-6" max="1000000.0" start="33.2554"/>
    <Float64 name="plant.viscous_friction" valueReference="1020" description="WaferStagePlant: True viscous friction Kv (= -A_bar (1 + delta_A) M with delta_A = +0.30)" causality="parameter" variability="fixed" unit="N.s/m" min="-1000000.0" max="1000000.0" start="14.196"/>
    <Float64 name="plant.coulomb_friction" valueReference="1021" description="WaferStagePlant: Coulomb friction level Fc (smoothed by tanh(p&apos;/coulomb_velocity))" causality="parameter" variability="fixed" unit="N" min="0.0" max="10000.0" start="0.2"/>
    <Float64 name="plant.coulomb_velocity" valueReference="1022" description="WaferStagePlant: Velocity scale v_c of the smoothed Coulomb friction" causality="parameter" variability="fixed" unit="m/s" min="1e-12" max="1.0" start="0.0001"/>
    <Float64 name="plant.cogging_force" valueReference="1023" description="WaferStagePlant: Cogging amplitude F_cog of F_ripple = F_cog sin(2 pi p/tau) + k_r Ke i sin(4 pi p/tau + 0.7)" causality="parameter" variability="fixed" unit="N" min="0.0" max="10000.0" start="0.5"/>
    <Float64 name="plant.ripple_factor" valueReference="1024" description="WaferStagePlant: Relative force ripple k_r" causality="parameter" variability="fixed" min="0.0" max="1.0" start="0.02"/>
    <Float64 name="plant.magnet_pitch" valueReference="1025" description="WaferStagePlant: Magnet pitch tau" causality="parameter" variability="fixed" unit="m" min="1e-6" max="10.0" start="0.024"/>
    <Float64 name="plant.cable_force" valueReference="1026" description="WaferStagePlant: Cable-slab force offset F_0 of F_cable = F_0 + k_c p" causality="parameter" variability="fixed" unit="N" min="-10000.0" max="10000.0" start="1.0"/>
    <Float64 name="plant.cable_stiffness" valueReference="1027" description="WaferStagePlant: Cable-slab stiffness k_c" causality="parameter" variability="fixed" unit="N/m" min="-1000000.0" max="1000000.0" start="50.0"/>
    <Float64 name="plant.disturbance_amplitude" valueReference="1028" description="WaferStagePlant: Amplitude a_d of the external disturbance d_ext = a_d sin(2 pi f_d t), as an acceleration (Case 1: 0, Case 2: 0.03)" causality="parameter" variability="tunable" unit="m/s2" min="-1000.0" max="1000.0" start="0.0"/>
    <Float64 name="plant.disturbance_frequency" valueReference="1029" description="WaferStagePlant: Frequency f_d of the external disturbance" causality="parameter" variability="tunable" unit="Hz" min="0.0" max="10000.0" start="1.0"/>
    <Float64 name="plant.current_limit" valueReference="1030" description="WaferStagePlant: Amplifier saturation i_max" causality="parameter" variability="fixed" unit="A" min="1e-6" max="10000.0" start="3.0"/>
    <Float64 name="plant.sensor_resolution" valueReference="1031" description="WaferStagePlant: Quantisation step q of the position sensor (0: no quantisation)" causality="parameter" variability="fixed" unit="m" min="0.0" max="0.01" start="1e-9"/>
    <Float64 name="plant.sensor_noise" valueReference="1032" description="WaferStagePlant: Standard deviation sigma of the Gaussian sensor noise (0: no noise)" causality="parameter" variability="fixed" unit="m" min="0.0" max="0.01" start="1e-9"/>
    <Int32 name="plant.noise_seed" valueReference="2001" description="WaferStagePlant: Seed of the sensor noise; the noise of sensor sample k depends only on (noise_seed, k)" causality="parameter" variability="fixed" min="0" max="2147483647" start="1"/>
    <Float64 name="plant.sensor_period" valueReference="1033" description="WaferStagePlant: Sensor sample period T_s: the sensor samples the position at t_0 + k T_s (time events in Model Exchange) and holds it until the next sample; sample k carries the noise of k = floor(t_k / T_s)" causality="parameter" variability="fixed" unit="s" min="1e-9" max="10.0" start="0.001"/>
    <Enumeration name="plant.integrator" valueReference="2002" description="WaferStagePlant: Integrator: DOPRI5 (2, default: adaptive steps, position within 1e-11 m of a reference over the scan) or RK4 (1: fixed substeps integrator_step)" causality="parameter" variability="fixed" declaredType="Integrator" min="1" max="2" start="2"/>
    <Float64 name="plant.integrator_step" valueReference="1034" description="WaferStagePlant: Time grid h_s: communication points within 1e-6 h_s of t_0 + j h_s snap to it (results independent of the master&apos;s rounding of t). RK4: the fixed substep (the last one of a communication step shortened to reach it). DOPRI5: steps are at least h_s / 100" causality="parameter" variability="fixed" unit="s" min="1e-9" max="1.0" start="0.0001"/>
    <Float64 name="plant.integrator_tolerance" valueReference="1035" description="WaferStagePlant: DOPRI5: a step is accepted when its embedded error estimate max(|dp|, |dv| * 1 s) is at most this (ignored by RK4)" causality="parameter" variability="fixed" unit="m" min="1e-18" max="1.0" start="1e-13"/>
    <Float64 name="plant.initial_position" valueReference="1036" description="WaferStagePlant: Position p at the start time" causality="parameter" variability="fixed" unit="m" min="-10.0" max="10.0" start="0.0"/>
    <Float64 name="plant.initial_velocity" valueReference="1037" description="WaferStagePlant: Velocity p&apos; at the start time" causality="parameter" variability="fixed" unit="m/s" min="-100.0" max="100.0" start="0.0"/>
    <Enumeration name="controller.algorithm" valueReference="2003" description="WaferStageController: Control law: 1 PID, 2 SMC, 3 FOSTA, 4 ANN_FSA" causality="parameter" variability="fixed" declaredType="Algorithm" min="1" max="4" start="4"/>
    <Float64 name="controller.sample_period" valueReference="1038" description="WaferStageController: Sample period T (&gt; 0)" causality="parameter" variability="fixed" unit="s" min="1e-9" max="10.0" start="0.001"/>
    <Float64 name="controller.A_nominal" valueReference="1039" description="WaferStageController: Nominal model p&apos;&apos; = A_nominal p&apos; + B_nominal u: A_bar (finite)" causality="parameter" variability="fixed" unit="1/s" min="-1000000.0" max="1000000.0" start="-1.092"/>
    <Float64 name="controller.B_nominal" valueReference="1040" description="WaferStageController: Nominal input gain B_bar in SI units (non-zero); FOSTA and ANN-FSA use B_nominal / length_unit" causality="parameter" variability="fixed" unit="m/(s2.A)" min="-1000000.0" max="1000000.0" start="3.9124"/>
    <Float64 name="controller.current_limit" valueReference="1041" description="WaferStageController: Output saturation +-current_limit (&gt; 0)" causality="parameter" variability="fixed" unit="A" min="1e-9" max="10000.0" start="3.0"/>
    <Float64 name="controller.length_unit" valueReference="1042" description="WaferStageController: Length unit of the FOSTA and ANN-FSA gains: e, e&apos;, z, the fractional term and the network are expressed in multiples of it (0.001: millimetres, as the paper&apos;s gains require)" causality="parameter" variability="fixed" unit="m" min="1e-12" max="1.0" start="0.001"/>
    <Float64 name="controller.pid_crossover_frequency" valueReference="1043" description="WaferStageController: PID: crossover frequency f_c, in (0, 1/(2 sample_period)); w_d = w_c/4, w_t = 4 w_c, w_i = w_c/10" causality="parameter" variability="fixed" unit="Hz" min="1e-6" max="1000000.0" start="30.0"/>
    <Boolean name="controller.pid_feedforward" valueReference="3001" description="WaferStageController: PID: add the acceleration feedforward (r&apos;&apos; - A_bar r&apos;)/B_bar" causality="parameter" variability="fixed" start="false"/>
    <Float64 name="controller.smc_lambda" valueReference="1044" description="WaferStageController: SMC: slope lambda of s = e&apos; + lambda e (&gt; 0), SI" causality="parameter" variability="fixed" unit="1/s" min="1e-9" max="1000000.0" start="175.0"/>
    <Float64 name="controller.smc_gain" valueReference="1045" description="WaferStageController: SMC: switching gain K of -(K/B_bar) sat(s/phi), SI" causality="parameter" variability="fixed" unit="m/s2" min="0.0" max="1000000.0" start="1.0"/>
    <Float64 name="controller.smc_boundary_layer" valueReference="1046" description="WaferStageController: SMC: boundary-layer width phi (&gt;= 0; 0 gives the sign function), SI" causality="parameter" variability="fixed" unit="m/s" min="0.0" max="1000.0" start="0.0033333333333333335"/>
    <Float64 name="controller.eta" valueReference="1047" description="WaferStageController: FOSTA/ANN-FSA: fractional order eta in (0, 1); the sliding variable uses D^(eta-1), the equivalent control D^eta" causality="parameter" variability="fixed" min="0.0" max="1.0" start="0.5"/>
    <Float64 name="controller.sig_exponent" valueReference="1048" description="WaferStageController: FOSTA/ANN-FSA: exponent a in (0, 1] of sig^a(e) = sgn(e)|e|^a" causality="parameter" variability="fixed" min="0.0" max="1.0" start="0.5"/>
    <Float64 name="controller.alpha1" valueReference="1049" description="WaferStageController: FOSTA/ANN-FSA: gain alpha1 (&gt;= 0) of the fractional term of z = e&apos; + alpha1 D^(eta-1) sig^a(e) + alpha2 e (in length_unit for FOSTA and ANN-FSA)" causality="parameter" variability="fixed" min="0.0" max="1000000000.0" start="0.001"/>
    <Float64 name="controller.alpha2" valueReference="1050" description="WaferStageController: FOSTA/ANN-FSA: gain alpha2 (&gt; 0) of the proportional term of z" causality="parameter" variability="fixed" unit="1/s" min="0.0" max="1000000000.0" start="175.0"/>
    <Float64 name="controller.h1" valueReference="1051" description="WaferStageController: FOSTA/ANN-FSA: super-twisting gain h1 (&gt; 0) of -h1 |z|^(1/2) sgn(z) (in length_unit for FOSTA and ANN-FSA)" causality="parameter" variability="fixed" min="0.0" max="1000000000.0" start="500.0"/>
    <Float64 name="controller.h2" valueReference="1052" description="WaferStageController: FOSTA/ANN-FSA: super-twisting integral gain h2 (&gt; 0) of omega&apos; = -h2 sgn(z)/2; the paper uses 30, Theorem 1 asks for h2 = rho^2 + rho (1 + h1) (see theorem_h2) (in length_unit for FOSTA and ANN-FSA)" causality="parameter" variability="fixed" min="0.0" max="1000000000.0" start="30.0"/>
    <Float64 name="controller.rho" valueReference="1053" description="WaferStageController: ANN-FSA: rho (&gt; 0) of the adaptive law and of Theorem 1" causality="parameter" variability="fixed" min="0.0" max="1000000.0" start="0.2"/>
    <Float64 name="controller.gamma" valueReference="1054" description="WaferStageController: ANN-FSA: adaptation gain gamma (&gt;= 0; 0 freezes the network at W = 0, giving FOSTA)" causality="parameter" variability="fixed" min="0.0" max="1000000000.0" start="1.0"/>
    <Float64 name="controller.nn_width" valueReference="1055" description="WaferStageController: ANN-FSA: width b_j (&gt; 0) of every Gaussian basis function h_j(x) = exp(-||x - c_j||^2 / (2 b_j^2))" causality="parameter" variability="fixed" min="0.0" max="1000000000.0" start="50.0"/>
    <Float64 name="controller.kappa" valueReference="1056" description="WaferStageController: ANN-FSA: cap of the discrete adaptation gain: Phi1&apos;(z) &lt;= kappa / (T gamma ||h||^2), in (0, 1]" causality="parameter" variability="fixed" min="0.0" max="1.0" start="0.5"/>
    <Float64 name="controller.nn_input_scale_z" valueReference="1057" description="WaferStageController: ANN-FSA: the network input is x = [z * nn_input_scale_z, z&apos; * nn_input_scale_dz] (&gt; 0)" causality="parameter" variability="fixed" min="0.0" max="1000000000.0" start="1.0"/>
    <Float64 name="controller.nn_input_scale_dz" valueReference="1058" description="WaferStageController: ANN-FSA: scale of the z&apos; component of the network input (&gt; 0)" causality="parameter" variability="fixed" min="0.0" max="1000000000.0" start="1.0"/>
    <Float64 name="controller.dz_filter_cutoff" valueReference="1059" description="WaferStageController: ANN-FSA: cut-off of the first-order low-pass filter on z&apos; (0: no filter)" causality="parameter" variability="fixed" unit="Hz" min="0.0" max="1000000.0" start="0.0"/>
    <Float64 name="controller.w_max" valueReference="1060" description="WaferStageController: ANN-FSA: projection radius ||W|| &lt;= w_max (0: no projection)" causality="parameter" variability="fixed" min="0.0" max="1000000000000.0" start="0.0"/>
    <Float64 name="controller.leakage" valueReference="1061" description="WaferStageController: ANN-FSA: sigma-leakage W&apos; = ... - leakage W (0: none)" causality="parameter" variability="fixed" unit="1/s" min="0.0" max="1000000.0" start="0.0"/>
    <Float64 name="controller.pid_kp" valueReference="1062" description="WaferStageController: PID: proportional gain Kp from |C(j w_c) P(j w_c)| = 1 with the nominal model" causality="calculatedParameter" variability="fixed" initial="calculated" unit="A/m"/>
    <Float64 name="controller.theorem_h2" valueReference="1063" description="WaferStageController: ANN-FSA: h2 = rho^2 + rho (1 + h1) that Theorem 1 of the paper requires (100.24 with the paper&apos;s rho, h1)" causality="calculatedParameter" variability="fixed" initial="calculated"/>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="1002" dependencies=""/>
    <Output valueReference="1003" dependencies=""/>
    <Output valueReference="1004" dependencies=""/>
    <Output valueReference="1005" dependencies=""/>
    <Output valueReference="1006" dependencies=""/>
    <Output valueReference="1007" dependencies=""/>
    <Output valueReference="1008" dependencies=""/>
    <Output valueReference="1009" dependencies=""/>
    <Output valueReference="3000" dependencies=""/>
    <InitialUnknown valueReference="1002"/>
    <InitialUnknown valueReference="1003"/>
    <InitialUnknown valueReference="1004"/>
    <InitialUnknown valueReference="1005"/>
    <InitialUnknown valueReference="1006"/>
    <InitialUnknown valueReference="1007"/>
    <InitialUnknown valueReference="1008"/>
    <InitialUnknown valueReference="1009"/>
    <InitialUnknown valueReference="3000"/>
    <InitialUnknown valueReference="1015"/>
    <InitialUnknown valueReference="1016"/>
    <InitialUnknown valueReference="1062"/>
    <InitialUnknown valueReference="1063"/>
  </ModelStructure>
</fmiModelDescription>

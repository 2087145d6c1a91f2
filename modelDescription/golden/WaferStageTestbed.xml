<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="WaferStageTestbed" guid="{86ad028c-cfeb-55a6-aec9-7735a94f0a01}" description="Closed loop ScanTrajectory -&gt; WaferStageController &lt;-&gt; WaferStagePlant inside one FMU, exchanged every `step` seconds exactly as the native master does (Jacobi), with running tracking metrics; one doStep may span the whole scan" generationTool="wafer-fmu 0.1.0 (revision REVISION)" variableNamingConvention="flat" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="WaferStageTestbed" needsExecutionTool="false" canHandleVariableCommunicationStepSize="true" canInterpolateInputs="false" maxOutputDerivativeOrder="0" canRunAsynchronuously="false" canBeInstantiatedOnlyOncePerProcess="false" canNotUseMemoryManagementFunctions="true" canGetAndSetFMUstate="true" canSerializeFMUstate="true" providesDirectionalDerivative="false"/>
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
    <SimpleType name="Integrator" description="Integrator of the plant inside a communication step">
      <Enumeration>
        <Item name="RK4" value="1" description="Classical Runge-Kutta with fixed substeps integrator_step (the plant&apos;s first integrator, for comparison)"/>
        <Item name="DOPRI5" value="2" description="Dormand-Prince 5(4) embedded pair with error control to integrator_tolerance, landing exactly on every communication point"/>
      </Enumeration>
    </SimpleType>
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
    <ScalarVariable name="step" valueReference="0" description="Internal communication step h of the loop; a doStep must span a whole number of them" causality="parameter" variability="fixed">
      <Real unit="s" min="1e-6" max="1.0" start="0.001"/>
    </ScalarVariable>
    <!-- index 2 -->
    <ScalarVariable name="divergence_limit" valueReference="1" description="A tracking error beyond this marks the loop as diverged: the simulation stops there, `diverged` becomes true and doStep returns fmi2Warning" causality="parameter" variability="fixed">
      <Real unit="m" min="1e-9" max="1000.0" start="0.001"/>
    </ScalarVariable>
    <!-- index 3 -->
    <ScalarVariable name="reference_position" valueReference="2" description="Reference position r at the last internal point" causality="output" variability="discrete" initial="calculated">
      <Real unit="m"/>
    </ScalarVariable>
    <!-- index 4 -->
    <ScalarVariable name="position_measured" valueReference="3" description="Measured stage position y at the last internal point" causality="output" variability="discrete" initial="calculated">
      <Real unit="m"/>
    </ScalarVariable>
    <!-- index 5 -->
    <ScalarVariable name="position" valueReference="4" description="True stage position p at the last internal point" causality="output" variability="discrete" initial="calculated">
      <Real unit="m"/>
    </ScalarVariable>
    <!-- index 6 -->
    <ScalarVariable name="tracking_error" valueReference="5" description="Tracking error y - r at the last internal point" causality="output" variability="discrete" initial="calculated">
      <Real unit="m"/>
    </ScalarVariable>
    <!-- index 7 -->
    <ScalarVariable name="current" valueReference="6" description="Controller output at the last internal point" causality="output" variability="discrete" initial="calculated">
      <Real unit="A"/>
    </ScalarVariable>
    <!-- index 8 -->
    <ScalarVariable name="rms_error" valueReference="7" description="RMS of the tracking error over every internal point so far (t = 0 included); final at the stop time" causality="output" variability="discrete" initial="calculated">
      <Real unit="m"/>
    </ScalarVariable>
    <!-- index 9 -->
    <ScalarVariable name="peak_error" valueReference="8" description="Largest |tracking error| over every internal point so far" causality="output" variability="discrete" initial="calculated">
      <Real unit="m"/>
    </ScalarVariable>
    <!-- index 10 -->
    <ScalarVariable name="current_rms" valueReference="9" description="RMS of the controller output over every internal point so far" causality="output" variability="discrete" initial="calculated">
      <Real unit="A"/>
    </ScalarVariable>
    <!-- index 11 -->
    <ScalarVariable name="diverged" valueReference="0" description="True once |tracking_error| exceeded divergence_limit or a component failed; the loop then stops, the metrics keep their last values and doStep returns fmi2Warning" causality="output" variability="discrete" initial="calculated">
      <Boolean/>
    </ScalarVariable>
    <!-- index 12 -->
    <ScalarVariable name="trajectory.scan_length" valueReference="10" description="ScanTrajectory: Stroke L of the scan 0 -&gt; L -&gt; 0" causality="parameter" variability="fixed">
      <Real unit="m" min="1e-6" max="10.0" start="0.04"/>
    </ScalarVariable>
    <!-- index 13 -->
    <ScalarVariable name="trajectory.scan_velocity" valueReference="11" description="ScanTrajectory: Constant scan velocity (peak velocity of each move); must be reachable within the stroke" causality="parameter" variability="fixed">
      <Real unit="m/s" min="1e-6" max="10.0" start="0.032"/>
    </ScalarVariable>
    <!-- index 14 -->
    <ScalarVariable name="trajectory.max_acceleration" valueReference="12" description="ScanTrajectory: Acceleration limit of the profile" causality="parameter" variability="fixed">
      <Real unit="m/s2" min="1e-6" max="1000.0" start="0.5"/>
    </ScalarVariable>
    <!-- index 15 -->
    <ScalarVariable name="trajectory.max_jerk" valueReference="13" description="ScanTrajectory: Jerk limit of the profile" causality="parameter" variability="fixed">
      <Real unit="m/s3" min="1e-6" max="1000000.0" start="50.0"/>
    </ScalarVariable>
    <!-- index 16 -->
    <ScalarVariable name="trajectory.dwell_time" valueReference="14" description="ScanTrajectory: Standstill before each move and at the end of the scan" causality="parameter" variability="fixed">
      <Real unit="s" min="0.0" max="1000.0" start="0.3"/>
    </ScalarVariable>
    <!-- index 17 -->
    <ScalarVariable name="trajectory.cycles" valueReference="0" description="ScanTrajectory: Number of back-and-forth cycles" causality="parameter" variability="fixed">
      <Integer min="1" max="100000" start="2"/>
    </ScalarVariable>
    <!-- index 18 -->
    <ScalarVariable name="trajectory.duration" valueReference="15" description="ScanTrajectory: Total scan time: cycles (2 dwell + 2 move) + dwell (6.796 s with the defaults)" causality="calculatedParameter" variability="fixed" initial="calculated">
      <Real unit="s"/>
    </ScalarVariable>
    <!-- index 19 -->
    <ScalarVariable name="trajectory.move_time" valueReference="16" description="ScanTrajectory: Duration of one move 0 -&gt; L (1.324 s with the defaults)" causality="calculatedParameter" variability="fixed" initial="calculated">
      <Real unit="s"/>
    </ScalarVariable>
    <!-- index 20 -->
    <ScalarVariable name="trajectory.sample_period" valueReference="17" description="ScanTrajectory: Grid t_0 + k T of the reference&apos;s samples: a communication point within 1e-6 T of a grid instant is evaluated at exactly that instant, so a master&apos;s rounding of time changes no value; other points are evaluated where they are" causality="parameter" variability="fixed">
      <Real unit="s" min="1e-9" max="1000.0" start="0.001"/>
    </ScalarVariable>
    <!-- index 21 -->
    <ScalarVariable name="plant.mass" valueReference="18" description="WaferStagePlant: Moving mass M" causality="parameter" variability="fixed">
      <Real unit="kg" min="0.001" max="10000.0" start="10.0"/>
    </ScalarVariable>
    <!-- index 22 -->
    <ScalarVariable name="plant.force_constant" valueReference="19" description="WaferStagePlant: True force constant Ke (= B_bar (1 + delta_B) M with delta_B = -0.15)" causality="parameter" variability="fixed">
      <Real unit="N/A" min="1e-6" max="1000000.0" start="33.2554"/>
    </ScalarVariable>
    <!-- index 23 -->
    <ScalarVariable name="plant.viscous_friction" valueReference="20" description="WaferStagePlant: True viscous friction Kv (= -A_bar (1 + delta_A) M with delta_A = +0.30)" causality="parameter" variability="fixed">
      <Real unit="N.s/m" min="-1000000.0" max="1000000.0" start="14.196"/>
    </ScalarVariable>
    <!-- index 24 -->
    <ScalarVariable name="plant.coulomb_friction" valueReference="21" description="WaferStagePlant: Coulomb friction level Fc (smoothed by tanh(p&apos;/coulomb_velocity))" causality="parameter" variability="fixed">
      <Real unit="N" min="0.0" max="10000.0" start="0.2"/>
    </ScalarVariable>
    <!-- index 25 -->
    <ScalarVariable name="plant.coulomb_velocity" valueReference="22" description="WaferStagePlant: Velocity scale v_c of the smoothed Coulomb friction" causality="parameter" variability="fixed">
      <Real unit="m/s" min="1e-12" max="1.0" start="0.0001"/>
    </ScalarVariable>
    <!-- index 26 -->
    <ScalarVariable name="plant.cogging_force" valueReference="23" description="WaferStagePlant: Cogging amplitude F_cog of F_ripple = F_cog sin(2 pi p/tau) + k_r Ke i sin(4 pi p/tau + 0.7)" causality="parameter" variability="fixed">
      <Real unit="N" min="0.0" max="10000.0" start="0.5"/>
    </ScalarVariable>
    <!-- index 27 -->
    <ScalarVariable name="plant.ripple_factor" valueReference="24" description="WaferStagePlant: Relative force ripple k_r" causality="parameter" variability="fixed">
      <Real min="0.0" max="1.0" start="0.02"/>
    </ScalarVariable>
    <!-- index 28 -->
    <ScalarVariable name="plant.magnet_pitch" valueReference="25" description="WaferStagePlant: Magnet pitch tau" causality="parameter" variability="fixed">
      <Real unit="m" min="1e-6" max="10.0" start="0.024"/>
    </ScalarVariable>
    <!-- index 29 -->
    <ScalarVariable name="plant.cable_force" valueReference="26" description="WaferStagePlant: Cable-slab force offset F_0 of F_cable = F_0 + k_c p" causality="parameter" variability="fixed">
      <Real unit="N" min="-10000.0" max="10000.0" start="1.0"/>
    </ScalarVariable>
    <!-- index 30 -->
    <ScalarVariable name="plant.cable_stiffness" valueReference="27" description="WaferStagePlant: Cable-slab stiffness k_c" causality="parameter" variability="fixed">
      <Real unit="N/m" min="-1000000.0" max="1000000.0" start="50.0"/>
    </ScalarVariable>
    <!-- index 31 -->
    <ScalarVariable name="plant.disturbance_amplitude" valueReference="28" description="WaferStagePlant: Amplitude a_d of the external disturbance d_ext = a_d sin(2 pi f_d t), as an acceleration (Case 1: 0, Case 2: 0.03)" causality="parameter" variability="tunable">
      <Real unit="m/s2" min="-1000.0" max="1000.0" start="0.0"/>
    </ScalarVariable>
    <!-- index 32 -->
    <ScalarVariable name="plant.disturbance_frequency" valueReference="29" description="WaferStagePlant: Frequency f_d of the external disturbance" causality="parameter" variability="tunable">
      <Real unit="Hz" min="0.0" max="10000.0" start="1.0"/>
    </ScalarVariable>
    <!-- index 33 -->
    <ScalarVariable name="plant.current_limit" valueReference="30" description="WaferStagePlant: Amplifier saturation i_max" causality="parameter" variability="fixed">
      <Real unit="A" min="1e-6" max="10000.0" start="3.0"/>
    </ScalarVariable>
    <!-- index 34 -->
    <ScalarVariable name="plant.sensor_resolution" valueReference="31" description="WaferStagePlant: Quantisation step q of the position sensor (0: no quantisation)" causality="parameter" variability="fixed">
      <Real unit="m" min="0.0" max="0.01" start="1e-9"/>
    </ScalarVariable>
    <!-- index 35 -->
    <ScalarVariable name="plant.sensor_noise" valueReference="32" description="WaferStagePlant: Standard deviation sigma of the Gaussian sensor noise (0: no noise)" causality="parameter" variability="fixed">
      <Real unit="m" min="0.0" max="0.01" start="1e-9"/>
    </ScalarVariable>
    <!-- index 36 -->
    <ScalarVariable name="plant.noise_seed" valueReference="1" description="WaferStagePlant: Seed of the sensor noise; the noise of sensor sample k depends only on (noise_seed, k)" causality="parameter" variability="fixed">
      <Integer min="0" max="2147483647" start="1"/>
    </ScalarVariable>
    <!-- index 37 -->
    <ScalarVariable name="plant.sensor_period" valueReference="33" description="WaferStagePlant: Sensor sample period T_s: the sensor samples the position at t_0 + k T_s (time events in Model Exchange) and holds it until the next sample; sample k carries the noise of k = floor(t_k / T_s)" causality="parameter" variability="fixed">
      <Real unit="s" min="1e-9" max="10.0" start="0.001"/>
    </ScalarVariable>
    <!-- index 38 -->
    <ScalarVariable name="plant.integrator" valueReference="2" description="WaferStagePlant: Integrator: DOPRI5 (2, default: adaptive steps, position within 1e-11 m of a reference over the scan) or RK4 (1: fixed substeps integrator_step)" causality="parameter" variability="fixed">
      <Enumeration declaredType="Integrator" min="1" max="2" start="2"/>
    </ScalarVariable>
    <!-- index 39 -->
    <ScalarVariable name="plant.integrator_step" valueReference="34" description="WaferStagePlant: Time grid h_s: communication points within 1e-6 h_s of t_0 + j h_s snap to it (results independent of the master&apos;s rounding of t). RK4: the fixed substep (the last one of a communication step shortened to reach it). DOPRI5: steps are at least h_s / 100" causality="parameter" variability="fixed">
      <Real unit="s" min="1e-9" max="1.0" start="0.0001"/>
    </ScalarVariable>
    <!-- index 40 -->
    <ScalarVariable name="plant.integrator_tolerance" valueReference="35" description="WaferStagePlant: DOPRI5: a step is accepted when its embedded error estimate max(|dp|, |dv| * 1 s) is at most this (ignored by RK4)" causality="parameter" variability="fixed">
      <Real unit="m" min="1e-18" max="1.0" start="1e-13"/>
    </ScalarVariable>
    <!-- index 41 -->
    <ScalarVariable name="plant.initial_position" valueReference="36" description="WaferStagePlant: Position p at the start time" causality="parameter" variability="fixed">
      <Real unit="m" min="-10.0" max="10.0" start="0.0"/>
    </ScalarVariable>
    <!-- index 42 -->
    <ScalarVariable name="plant.initial_velocity" valueReference="37" description="WaferStagePlant: Velocity p&apos; at the start time" causality="parameter" variability="fixed">
      <Real unit="m/s" min="-100.0" max="100.0" start="0.0"/>
    </ScalarVariable>
    <!-- index 43 -->
    <ScalarVariable name="controller.algorithm" valueReference="3" description="WaferStageController: Control law: 1 PID, 2 SMC, 3 FOSTA, 4 ANN_FSA" causality="parameter" variability="fixed">
      <Enumeration declaredType="Algorithm" min="1" max="4" start="4"/>
    </ScalarVariable>
    <!-- index 44 -->
    <ScalarVariable name="controller.sample_period" valueReference="38" description="WaferStageController: Sample period T (&gt; 0)" causality="parameter" variability="fixed">
      <Real unit="s" min="1e-9" max="10.0" start="0.001"/>
    </ScalarVariable>
    <!-- index 45 -->
    <ScalarVariable name="controller.A_nominal" valueReference="39" description="WaferStageController: Nominal model p&apos;&apos; = A_nominal p&apos; + B_nominal u: A_bar (finite)" causality="parameter" variability="fixed">
      <Real unit="1/s" min="-1000000.0" max="1000000.0" start="-1.092"/>
    </ScalarVariable>
    <!-- index 46 -->
    <ScalarVariable name="controller.B_nominal" valueReference="40" description="WaferStageController: Nominal input gain B_bar in SI units (non-zero); FOSTA and ANN-FSA use B_nominal / length_unit" causality="parameter" variability="fixed">
      <Real unit="m/(s2.A)" min="-1000000.0" max="1000000.0" start="3.9124"/>
    </ScalarVariable>
    <!-- index 47 -->
    <ScalarVariable name="controller.current_limit" valueReference="41" description="WaferStageController: Output saturation +-current_limit (&gt; 0)" causality="parameter" variability="fixed">
      <Real unit="A" min="1e-9" max="10000.0" start="3.0"/>
    </ScalarVariable>
    <!-- index 48 -->
    <ScalarVariable name="controller.length_unit" valueReference="42" description="WaferStageController: Length unit of the FOSTA and ANN-FSA gains: e, e&apos;, z, the fractional term and the network are expressed in multiples of it (0.001: millimetres, as the paper&apos;s gains require)" causality="parameter" variability="fixed">
      <Real unit="m" min="1e-12" max="1.0" start="0.001"/>
    </ScalarVariable>
    <!-- index 49 -->
    <ScalarVariable name="controller.pid_crossover_frequency" valueReference="43" description="WaferStageController: PID: crossover frequency f_c, in (0, 1/(2 sample_period)); w_d = w_c/4, w_t = 4 w_c, w_i = w_c/10" causality="parameter" variability="fixed">
      <Real unit="Hz" min="1e-6" max="1000000.0" start="30.0"/>
    </ScalarVariable>
    <!-- index 50 -->
    <ScalarVariable name="controller.pid_feedforward" valueReference="1" description="WaferStageController: PID: add the acceleration feedforward (r&apos;&apos; - A_bar r&apos;)/B_bar" causality="parameter" variability="fixed">
      <Boolean start="false"/>
    </ScalarVariable>
    <!-- index 51 -->
    <ScalarVariable name="controller.smc_lambda" valueReference="44" description="WaferStageController: SMC: slope lambda of s = e&apos; + lambda e (&gt; 0), SI" causality="parameter" variability="fixed">
      <Real unit="1/s" min="1e-9" max="1000000.0" start="175.0"/>
    </ScalarVariable>
    <!-- index 52 -->
    <ScalarVariable name="controller.smc_gain" valueReference="45" description="WaferStageController: SMC: switching gain K of -(K/B_bar) sat(s/phi), SI" causality="parameter" variability="fixed">
      <Real unit="m/s2" min="0.0" max="1000000.0" start="1.0"/>
    </ScalarVariable>
    <!-- index 53 -->
    <ScalarVariable name="controller.smc_boundary_layer" valueReference="46" description="WaferStageController: SMC: boundary-layer width phi (&gt;= 0; 0 gives the sign function), SI" causality="parameter" variability="fixed">
      <Real unit="m/s" min="0.0" max="1000.0" start="0.0033333333333333335"/>
    </ScalarVariable>
    <!-- index 54 -->
    <ScalarVariable name="controller.eta" valueReference="47" description="WaferStageController: FOSTA/ANN-FSA: fractional order eta in (0, 1); the sliding variable uses D^(eta-1), the equivalent control D^eta" causality="parameter" variability="fixed">
      <Real min="0.0" max="1.0" start="0.5"/>
    </ScalarVariable>
    <!-- index 55 -->
    <ScalarVariable name="controller.sig_exponent" valueReference="48" description="WaferStageController: FOSTA/ANN-FSA: exponent a in (0, 1] of sig^a(e) = sgn(e)|e|^a" causality="parameter" variability="fixed">
      <Real min="0.0" max="1.0" start="0.5"/>
    </ScalarVariable>
    <!-- index 56 -->
    <ScalarVariable name="controller.alpha1" valueReference="49" description="WaferStageController: FOSTA/ANN-FSA: gain alpha1 (&gt;= 0) of the fractional term of z = e&apos; + alpha1 D^(eta-1) sig^a(e) + alpha2 e (in length_unit for FOSTA and ANN-FSA)" causality="parameter" variability="fixed">
      <Real min="0.0" max="1000000000.0" start="0.001"/>
    </ScalarVariable>
    <!-- index 57 -->
    <ScalarVariable name="controller.alpha2" valueReference="50" description="WaferStageController: FOSTA/ANN-FSA: gain alpha2 (&gt; 0) of the proportional term of z" causality="parameter" variability="fixed">
      <Real unit="1/s" min="0.0" max="1000000000.0" start="175.0"/>
    </ScalarVariable>
    <!-- index 58 -->
    <ScalarVariable name="controller.h1" valueReference="51" description="WaferStageController: FOSTA/ANN-FSA: super-twisting gain h1 (&gt; 0) of -h1 |z|^(1/2) sgn(z) (in length_unit for FOSTA and ANN-FSA)" causality="parameter" variability="fixed">
      <Real min="0.0" max="1000000000.0" start="500.0"/>
    </ScalarVariable>
    <!-- index 59 -->
    <ScalarVariable name="controller.h2" valueReference="52" description="WaferStageController: FOSTA/ANN-FSA: super-twisting integral gain h2 (&gt; 0) of omega&apos; = -h2 sgn(z)/2; the paper uses 30, Theorem 1 asks for h2 = rho^2 + rho (1 + h1) (see theorem_h2) (in length_unit for FOSTA and ANN-FSA)" causality="parameter" variability="fixed">
      <Real min="0.0" max="1000000000.0" start="30.0"/>
    </ScalarVariable>
    <!-- index 60 -->
    <ScalarVariable name="controller.rho" valueReference="53" description="WaferStageController: ANN-FSA: rho (&gt; 0) of the adaptive law and of Theorem 1" causality="parameter" variability="fixed">
      <Real min="0.0" max="1000000.0" start="0.2"/>
    </ScalarVariable>
    <!-- index 61 -->
    <ScalarVariable name="controller.gamma" valueReference="54" description="WaferStageController: ANN-FSA: adaptation gain gamma (&gt;= 0; 0 freezes the network at W = 0, giving FOSTA)" causality="parameter" variability="fixed">
      <Real min="0.0" max="1000000000.0" start="1.0"/>
    </ScalarVariable>
    <!-- index 62 -->
    <ScalarVariable name="controller.nn_width" valueReference="55" description="WaferStageController: ANN-FSA: width b_j (&gt; 0) of every Gaussian basis function h_j(x) = exp(-||x - c_j||^2 / (2 b_j^2))" causality="parameter" variability="fixed">
      <Real min="0.0" max="1000000000.0" start="50.0"/>
    </ScalarVariable>
    <!-- index 63 -->
    <ScalarVariable name="controller.kappa" valueReference="56" description="WaferStageController: ANN-FSA: cap of the discrete adaptation gain: Phi1&apos;(z) &lt;= kappa / (T gamma ||h||^2), in (0, 1]" causality="parameter" variability="fixed">
      <Real min="0.0" max="1.0" start="0.5"/>
    </ScalarVariable>
    <!-- index 64 -->
    <ScalarVariable name="controller.nn_input_scale_z" valueReference="57" description="WaferStageController: ANN-FSA: the network input is x = [z * nn_input_scale_z, z&apos; * nn_input_scale_dz] (&gt; 0)" causality="parameter" variability="fixed">
      <Real min="0.0" max="1000000000.0" start="1.0"/>
    </ScalarVariable>
    <!-- index 65 -->
    <ScalarVariable name="controller.nn_input_scale_dz" valueReference="58" description="WaferStageController: ANN-FSA: scale of the z&apos; component of the network input (&gt; 0)" causality="parameter" variability="fixed">
      <Real min="0.0" max="1000000000.0" start="1.0"/>
    </ScalarVariable>
    <!-- index 66 -->
    <ScalarVariable name="controller.dz_filter_cutoff" valueReference="59" description="WaferStageController: ANN-FSA: cut-off of the first-order low-pass filter on z&apos; (0: no filter)" causality="parameter" variability="fixed">
      <Real unit="Hz" min="0.0" max="1000000.0" start="0.0"/>
    </ScalarVariable>
    <!-- index 67 -->
    <ScalarVariable name="controller.w_max" valueReference="60" description="WaferStageController: ANN-FSA: projection radius ||W|| &lt;= w_max (0: no projection)" causality="parameter" variability="fixed">
      <Real min="0.0" max="1000000000000.0" start="0.0"/>
    </ScalarVariable>
    <!-- index 68 -->
    <ScalarVariable name="controller.leakage" valueReference="61" description="WaferStageController: ANN-FSA: sigma-leakage W&apos; = ... - leakage W (0: none)" causality="parameter" variability="fixed">
      <Real unit="1/s" min="0.0" max="1000000.0" start="0.0"/>
    </ScalarVariable>
    <!-- index 69 -->
    <ScalarVariable name="controller.pid_kp" valueReference="62" description="WaferStageController: PID: proportional gain Kp from |C(j w_c) P(j w_c)| = 1 with the nominal model" causality="calculatedParameter" variability="fixed" initial="calculated">
      <Real unit="A/m"/>
    </ScalarVariable>
    <!-- index 70 -->
    <ScalarVariable name="controller.theorem_h2" valueReference="63" description="WaferStageController: ANN-FSA: h2 = rho^2 + rho (1 + h1) that Theorem 1 of the paper requires (100.24 with the paper&apos;s rho, h1)" causality="calculatedParameter" variability="fixed" initial="calculated">
      <Real/>
    </ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="3" dependencies=""/>
      <Unknown index="4" dependencies=""/>
      <Unknown index="5" dependencies=""/>
      <Unknown index="6" dependencies=""/>
      <Unknown index="7" dependencies=""/>
      <Unknown index="8" dependencies=""/>
      <Unknown index="9" dependencies=""/>
      <Unknown index="10" dependencies=""/>
      <Unknown index="11" dependencies=""/>
    </Outputs>
    <InitialUnknowns>
      <Unknown index="3"/>
      <Unknown index="4"/>
      <Unknown index="5"/>
      <Unknown index="6"/>
      <Unknown index="7"/>
      <Unknown index="8"/>
      <Unknown index="9"/>
      <Unknown index="10"/>
      <Unknown index="11"/>
      <Unknown index="18"/>
      <Unknown index="19"/>
      <Unknown index="69"/>
      <Unknown index="70"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>

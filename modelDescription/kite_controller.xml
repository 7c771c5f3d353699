<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription
  fmiVersion="2.0"
  modelName="kite_controller"
  guid="{2755598b-c347-730e-91f4-be7b44665620}"
  description="Kite path-following controller with input-delay compensation: LMS turn-rate law, prediction, NLGL guidance on the sphere, proportional steering"
  version="0.1.0"
  generationTool="kitefmu fmi2-cosim 0.1.0"
  variableNamingConvention="flat"
  numberOfEventIndicators="0">
  <CoSimulation
    modelIdentifier="kite_controller"
    needsExecutionTool="false"
    canHandleVariableCommunicationStepSize="true"
    canInterpolateInputs="false"
    maxOutputDerivativeOrder="0"
    canRunAsynchronuously="false"
    canBeInstantiatedOnlyOncePerProcess="false"
    canNotUseMemoryManagementFunctions="true"
    canGetAndSetFMUstate="true"
    canSerializeFMUstate="true"
    providesDirectionalDerivative="false"/>
  <UnitDefinitions>
    <Unit name="1">
      <BaseUnit/>
    </Unit>
    <Unit name="1/m">
      <BaseUnit m="-1"/>
    </Unit>
    <Unit name="1/rad">
      <BaseUnit rad="-1"/>
    </Unit>
    <Unit name="1/s">
      <BaseUnit s="-1"/>
    </Unit>
    <Unit name="Hz">
      <BaseUnit s="-1"/>
    </Unit>
    <Unit name="m">
      <BaseUnit m="1"/>
    </Unit>
    <Unit name="m/s">
      <BaseUnit m="1" s="-1"/>
    </Unit>
    <Unit name="rad">
      <BaseUnit rad="1"/>
      <DisplayUnit name="deg" factor="57.29577951308232"/>
    </Unit>
    <Unit name="rad/s">
      <BaseUnit s="-1" rad="1"/>
      <DisplayUnit name="deg/s" factor="57.29577951308232"/>
    </Unit>
    <Unit name="rad2/s">
      <BaseUnit s="-1" rad="2"/>
    </Unit>
    <Unit name="s">
      <BaseUnit s="1"/>
    </Unit>
  </UnitDefinitions>
  <LogCategories>
    <Category name="logEvents" description="Initialization, steps and other events"/>
    <Category name="logStatusWarning" description="Messages logged with status fmi2Warning"/>
    <Category name="logStatusDiscard" description="Messages logged with status fmi2Discard"/>
    <Category name="logStatusError" description="Messages logged with status fmi2Error"/>
    <Category name="logStatusFatal" description="Messages logged with status fmi2Fatal"/>
    <Category name="logAll" description="Every message"/>
  </LogCategories>
  <DefaultExperiment startTime="0" stopTime="60" stepSize="0.03"/>
  <ModelVariables>
    <!-- index 1 -->
    <ScalarVariable name="theta" valueReference="0" description="Measured theta (angle from the wind axis), at the start of the step" causality="input" variability="continuous">
      <Real start="0.5" unit="rad"/>
    </ScalarVariable>
    <!-- index 2 -->
    <ScalarVariable name="phi" valueReference="1" description="Measured phi, at the start of the step" causality="input" variability="continuous">
      <Real start="0" unit="rad"/>
    </ScalarVariable>
    <!-- index 3 -->
    <ScalarVariable name="psi" valueReference="2" description="Measured heading psi (used only with use_measured_heading)" causality="input" variability="continuous">
      <Real start="0" unit="rad"/>
    </ScalarVariable>
    <!-- index 4 -->
    <ScalarVariable name="psi_dot" valueReference="3" description="Measured turn rate (used only with use_measured_heading)" causality="input" variability="continuous">
      <Real start="0" unit="rad/s"/>
    </ScalarVariable>
    <!-- index 5 -->
    <ScalarVariable name="Ts" valueReference="4" description="Sample period: sample k runs at start time + k·Ts, in the communication step that holds it" causality="parameter" variability="fixed" initial="exact">
      <Real start="0.03" min="0.001" max="1" unit="s"/>
    </ScalarVariable>
    <!-- index 6 -->
    <ScalarVariable name="tau_hat" valueReference="5" description="Nominal input delay: the delay search&apos;s starting guess (without the search, N_d = tau_hat / Ts samples are predicted)" causality="parameter" variability="fixed" initial="exact">
      <Real start="0.18" min="0" max="5" unit="s"/>
    </ScalarVariable>
    <!-- index 7 -->
    <ScalarVariable name="L" valueReference="6" description="Tether length L (Eq. 1, 15)" causality="parameter" variability="fixed" initial="exact">
      <Real start="25" min="1" max="2000" unit="m"/>
    </ScalarVariable>
    <!-- index 8 -->
    <ScalarVariable name="E" valueReference="7" description="Glide ratio E of the prediction model (Eq. 1a, 3)" causality="parameter" variability="fixed" initial="exact">
      <Real start="5" min="0.5" max="50" unit="1"/>
    </ScalarVariable>
    <!-- index 9 -->
    <ScalarVariable name="g" valueReference="8" description="Steering gain g (Eq. 15, and the LMS start weight)" causality="parameter" variability="fixed" initial="exact">
      <Real start="1.2" min="0.001" max="100" unit="1/m"/>
    </ScalarVariable>
    <!-- index 10 -->
    <ScalarVariable name="w_hat" valueReference="9" description="Fixed wind-speed estimate of the prediction (Eq. 2)" causality="parameter" variability="fixed" initial="exact">
      <Real start="7" min="0.1" max="50" unit="m/s"/>
    </ScalarVariable>
    <!-- index 11 -->
    <ScalarVariable name="k_p" valueReference="10" description="Proportional gain K_P (Eq. 15): geodesic curvature per rad of velocity-angle error" causality="parameter" variability="fixed" initial="exact">
      <Real start="16" min="0" max="1000" unit="1/rad"/>
    </ScalarVariable>
    <!-- index 12 -->
    <ScalarVariable name="m" valueReference="11" description="Geodesic radius of the NLGL auxiliary circle" causality="parameter" variability="fixed" initial="exact">
      <Real start="0.11" min="0.001" max="1" unit="rad"/>
    </ScalarVariable>
    <!-- index 13 -->
    <ScalarVariable name="delta" valueReference="12" description="NLGL search window [s_k, s_k + delta] along the path (l_d / 7 for the default path)" causality="parameter" variability="fixed" initial="exact">
      <Real start="0.31" min="0.001" max="6" unit="rad"/>
    </ScalarVariable>
    <!-- index 14 -->
    <ScalarVariable name="v_min" valueReference="13" description="Least VTP speed along the unit-sphere path (Eq. 12)" causality="parameter" variability="fixed" initial="exact">
      <Real start="0" min="0" max="100" unit="rad/s"/>
    </ScalarVariable>
    <!-- index 15 -->
    <ScalarVariable name="v_max" valueReference="14" description="Greatest VTP speed along the unit-sphere path (Eq. 12): l_d / (35 Ts) for the default path" causality="parameter" variability="fixed" initial="exact">
      <Real start="2.1" min="0" max="100" unit="rad/s"/>
    </ScalarVariable>
    <!-- index 16 -->
    <ScalarVariable name="u_max" valueReference="15" description="Input saturation" causality="parameter" variability="fixed" initial="exact">
      <Real start="0.3" min="0" max="1" unit="1"/>
    </ScalarVariable>
    <!-- index 17 -->
    <ScalarVariable name="f_c" valueReference="16" description="Cut-off of the first-order Butterworth output filter (below 1/(2 Ts))" causality="parameter" variability="fixed" initial="exact">
      <Real start="7" min="0.01" max="1000" unit="Hz"/>
    </ScalarVariable>
    <!-- index 18 -->
    <ScalarVariable name="mu" valueReference="17" description="Step size of the normalised LMS (Eq. 8): fraction of the error corrected per sample" causality="parameter" variability="fixed" initial="exact">
      <Real start="0.05" min="0" max="1.9" unit="1"/>
    </ScalarVariable>
    <!-- index 19 -->
    <ScalarVariable name="l_lms" valueReference="18" description="LMS filter length (look-back l_lms * Ts)" causality="parameter" variability="fixed" initial="exact">
      <Integer start="20" min="1" max="200"/>
    </ScalarVariable>
    <!-- index 20 -->
    <ScalarVariable name="delay_compensation" valueReference="19" description="Steer on the state predicted N_d samples ahead (false: on the current estimate)" causality="parameter" variability="fixed" initial="exact">
      <Boolean start="true"/>
    </ScalarVariable>
    <!-- index 21 -->
    <ScalarVariable name="use_measured_heading" valueReference="20" description="Use the psi and psi_dot inputs instead of estimating the heading from theta and phi" causality="parameter" variability="fixed" initial="exact">
      <Boolean start="false"/>
    </ScalarVariable>
    <!-- index 22 -->
    <ScalarVariable name="path_file" valueReference="21" description="CSV path file (header theta,phi; radians; flight order; closed; &gt;= 20 points): absolute, or relative to the FMU&apos;s resources folder (a file shipped inside the .fmu) and else to the working directory; empty: the built-in figure-of-eight" causality="parameter" variability="fixed" initial="exact">
      <String start=""/>
    </ScalarVariable>
    <!-- index 23 -->
    <ScalarVariable name="path_theta_c" valueReference="22" description="Built-in figure-of-eight: centre theta" causality="parameter" variability="fixed" initial="exact">
      <Real start="0.5" min="0.01" max="1.56" unit="rad"/>
    </ScalarVariable>
    <!-- index 24 -->
    <ScalarVariable name="path_phi_c" valueReference="23" description="Built-in figure-of-eight: centre phi" causality="parameter" variability="fixed" initial="exact">
      <Real start="0" min="-1.5" max="1.5" unit="rad"/>
    </ScalarVariable>
    <!-- index 25 -->
    <ScalarVariable name="path_width" valueReference="24" description="Built-in figure-of-eight: geodesic width" causality="parameter" variability="fixed" initial="exact">
      <Real start="0.84" min="0.01" max="1.4" unit="rad"/>
    </ScalarVariable>
    <!-- index 26 -->
    <ScalarVariable name="path_height" valueReference="25" description="Built-in figure-of-eight: geodesic height" causality="parameter" variability="fixed" initial="exact">
      <Real start="0.3" min="0.01" max="1.4" unit="rad"/>
    </ScalarVariable>
    <!-- index 27 -->
    <ScalarVariable name="lms_warm_start" valueReference="26" description="Start the LMS weights at [g, 0, ...] (Eq. 5) instead of zeros" causality="parameter" variability="fixed" initial="exact">
      <Boolean start="true"/>
    </ScalarVariable>
    <!-- index 28 -->
    <ScalarVariable name="observer_sigma" valueReference="27" description="Heading observer: standard deviation of the theta and phi measurements" causality="parameter" variability="fixed" initial="exact">
      <Real start="0.001" min="0.000001" max="1" unit="rad"/>
    </ScalarVariable>
    <!-- index 29 -->
    <ScalarVariable name="observer_q_heading" valueReference="28" description="Heading observer: process noise density of psi, trust in the turn-rate law" causality="parameter" variability="fixed" initial="exact">
      <Real start="0.01" min="0.000000001" max="100" unit="rad2/s"/>
    </ScalarVariable>
    <!-- index 30 -->
    <ScalarVariable name="u" valueReference="29" description="Steering command u_k after saturation and the low-pass filter" causality="output" variability="discrete" initial="calculated">
      <Real unit="1"/>
    </ScalarVariable>
    <!-- index 31 -->
    <ScalarVariable name="gamma" valueReference="30" description="Current velocity angle estimate (Eq. 3)" causality="output" variability="discrete" initial="calculated">
      <Real unit="rad"/>
    </ScalarVariable>
    <!-- index 32 -->
    <ScalarVariable name="gamma_des" valueReference="31" description="Desired velocity angle towards the VTP (Eq. 13)" causality="output" variability="discrete" initial="calculated">
      <Real unit="rad"/>
    </ScalarVariable>
    <!-- index 33 -->
    <ScalarVariable name="gamma_hat" valueReference="32" description="Velocity angle of the predicted state (Eq. 14)" causality="output" variability="discrete" initial="calculated">
      <Real unit="rad"/>
    </ScalarVariable>
    <!-- index 34 -->
    <ScalarVariable name="theta_hat" valueReference="33" description="Predicted theta N_d samples ahead (the current estimate without compensation)" causality="output" variability="discrete" initial="calculated">
      <Real unit="rad"/>
    </ScalarVariable>
    <!-- index 35 -->
    <ScalarVariable name="phi_hat" valueReference="34" description="Predicted phi N_d samples ahead" causality="output" variability="discrete" initial="calculated">
      <Real unit="rad"/>
    </ScalarVariable>
    <!-- index 36 -->
    <ScalarVariable name="psi_hat" valueReference="35" description="Predicted psi N_d samples ahead" causality="output" variability="discrete" initial="calculated">
      <Real unit="rad"/>
    </ScalarVariable>
    <!-- index 37 -->
    <ScalarVariable name="s_vtp" valueReference="36" description="Arc length of the virtual target point, in [0, l_d)" causality="output" variability="discrete" initial="calculated">
      <Real unit="rad"/>
    </ScalarVariable>
    <!-- index 38 -->
    <ScalarVariable name="cross_track" valueReference="37" description="Signed geodesic distance of the current estimate from the path" causality="output" variability="discrete" initial="calculated">
      <Real unit="rad"/>
    </ScalarVariable>
    <!-- index 39 -->
    <ScalarVariable name="lms_error" valueReference="38" description="LMS error e_k of the corrected turn rate (Eq. 7)" causality="output" variability="discrete" initial="calculated">
      <Real unit="rad/s"/>
    </ScalarVariable>
    <!-- index 40 -->
    <ScalarVariable name="n_d" valueReference="39" description="Delay in samples N_d" causality="output" variability="discrete" initial="calculated">
      <Integer/>
    </ScalarVariable>
    <!-- index 41 -->
    <ScalarVariable name="u_raw" valueReference="40" description="Command of Eq. 15 after saturation, before the filter" causality="output" variability="discrete" initial="calculated">
      <Real unit="1"/>
    </ScalarVariable>
    <!-- index 42 -->
    <ScalarVariable name="saturated" valueReference="41" description="Eq. 15 reached u_max at this sample" causality="output" variability="discrete" initial="calculated">
      <Boolean/>
    </ScalarVariable>
    <!-- index 43 -->
    <ScalarVariable name="theta_est" valueReference="42" description="Current estimate of theta" causality="output" variability="discrete" initial="calculated">
      <Real unit="rad"/>
    </ScalarVariable>
    <!-- index 44 -->
    <ScalarVariable name="phi_est" valueReference="43" description="Current estimate of phi" causality="output" variability="discrete" initial="calculated">
      <Real unit="rad"/>
    </ScalarVariable>
    <!-- index 45 -->
    <ScalarVariable name="psi_est" valueReference="44" description="Current estimate of psi (observer, or the input with use_measured_heading)" causality="output" variability="discrete" initial="calculated">
      <Real unit="rad"/>
    </ScalarVariable>
    <!-- index 46 -->
    <ScalarVariable name="psi_dot_est" valueReference="45" description="Turn rate of the adaptive model at the current estimate" causality="output" variability="discrete" initial="calculated">
      <Real unit="rad/s"/>
    </ScalarVariable>
    <!-- index 47 -->
    <ScalarVariable name="path_length" valueReference="46" description="Length l_d of the desired path" causality="output" variability="discrete" initial="calculated">
      <Real unit="rad"/>
    </ScalarVariable>
    <!-- index 48 -->
    <ScalarVariable name="curvature_feedforward" valueReference="47" description="Add u_ff = kappa_g / (L g), the path&apos;s curvature at the point nearest the predicted position (Sec. V)" causality="parameter" variability="fixed" initial="exact">
      <Boolean start="false"/>
    </ScalarVariable>
    <!-- index 49 -->
    <ScalarVariable name="online_delay_identification" valueReference="48" description="Kept for compatibility: true turns delay_search on (the search replaced the on-line Eq. 17 fit); false leaves delay_search as it is" causality="parameter" variability="fixed" initial="exact">
      <Boolean start="false"/>
    </ScalarVariable>
    <!-- index 50 -->
    <ScalarVariable name="prediction_extra" valueReference="49" description="Samples the prediction looks beyond N_d, the commands not yet given held at the last one (0: the paper&apos;s prediction)" causality="parameter" variability="fixed" initial="exact">
      <Integer start="0" min="0" max="50"/>
    </ScalarVariable>
    <!-- index 51 -->
    <ScalarVariable name="observer_q_wind" valueReference="50" description="Heading observer: process noise density of the wind scale c (wind = c w_hat, estimated from the speed along the path); 0 keeps w_hat fixed as the paper does" causality="parameter" variability="fixed" initial="exact">
      <Real start="0.01" min="0" max="10" unit="1/s"/>
    </ScalarVariable>
    <!-- index 52 -->
    <ScalarVariable name="w_est" valueReference="51" description="The wind the prediction flies: c w_hat" causality="output" variability="discrete" initial="calculated">
      <Real unit="m/s"/>
    </ScalarVariable>
    <!-- index 53 -->
    <ScalarVariable name="delay_search" valueReference="52" description="Find the effective loop delay on-line (candidates delay_min..delay_max scored by how well each explains the measured positions over the last 0.45 s, at least 8 samples) and predict that far; false: N_d = tau_hat / Ts" causality="parameter" variability="fixed" initial="exact">
      <Boolean start="true"/>
    </ScalarVariable>
    <!-- index 54 -->
    <ScalarVariable name="delay_min" valueReference="53" description="Least delay the search considers" causality="parameter" variability="fixed" initial="exact">
      <Real start="0" min="0" max="5" unit="s"/>
    </ScalarVariable>
    <!-- index 55 -->
    <ScalarVariable name="delay_max" valueReference="54" description="Greatest delay the search considers (a warning is logged when the best delay sits at either end of the range)" causality="parameter" variability="fixed" initial="exact">
      <Real start="0.6" min="0" max="5" unit="s"/>
    </ScalarVariable>
    <!-- index 56 -->
    <ScalarVariable name="delay" valueReference="55" description="The delay in use: N_d Ts" causality="output" variability="discrete" initial="calculated">
      <Real unit="s"/>
    </ScalarVariable>
    <!-- index 57 -->
    <ScalarVariable name="delay_confidence" valueReference="56" description="The search&apos;s posterior probability of the delay in use, 0 to 1 (1 without the search)" causality="output" variability="discrete" initial="calculated">
      <Real unit="1"/>
    </ScalarVariable>
    <!-- index 58 -->
    <ScalarVariable name="delay_best" valueReference="57" description="The delay the search scores best now; it becomes the delay in use when it wins by a clear margin" causality="output" variability="discrete" initial="calculated">
      <Real unit="s"/>
    </ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="30" dependencies=""/>
      <Unknown index="31" dependencies=""/>
      <Unknown index="32" dependencies=""/>
      <Unknown index="33" dependencies=""/>
      <Unknown index="34" dependencies=""/>
      <Unknown index="35" dependencies=""/>
      <Unknown index="36" dependencies=""/>
      <Unknown index="37" dependencies=""/>
      <Unknown index="38" dependencies=""/>
      <Unknown index="39" dependencies=""/>
      <Unknown index="40" dependencies=""/>
      <Unknown index="41" dependencies=""/>
      <Unknown index="42" dependencies=""/>
      <Unknown index="43" dependencies=""/>
      <Unknown index="44" dependencies=""/>
      <Unknown index="45" dependencies=""/>
      <Unknown index="46" dependencies=""/>
      <Unknown index="47" dependencies=""/>
      <Unknown index="52" dependencies=""/>
      <Unknown index="56" dependencies=""/>
      <Unknown index="57" dependencies=""/>
      <Unknown index="58" dependencies=""/>
    </Outputs>
    <InitialUnknowns>
      <Unknown index="30" dependencies=""/>
      <Unknown index="31" dependencies=""/>
      <Unknown index="32" dependencies=""/>
      <Unknown index="33" dependencies=""/>
      <Unknown index="34" dependencies="1"/>
      <Unknown index="35" dependencies="2"/>
      <Unknown index="36" dependencies=""/>
      <Unknown index="37" dependencies=""/>
      <Unknown index="38" dependencies=""/>
      <Unknown index="39" dependencies=""/>
      <Unknown index="40" dependencies="5 6 49 53 54 55"/>
      <Unknown index="41" dependencies=""/>
      <Unknown index="42" dependencies=""/>
      <Unknown index="43" dependencies="1"/>
      <Unknown index="44" dependencies="2"/>
      <Unknown index="45" dependencies=""/>
      <Unknown index="46" dependencies=""/>
      <Unknown index="47" dependencies="22 23 24 25 26"/>
      <Unknown index="52" dependencies="10"/>
      <Unknown index="56" dependencies="5 6 49 53 54 55"/>
      <Unknown index="57" dependencies="49 53"/>
      <Unknown index="58" dependencies="5 6 49 53 54 55"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>

<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription
  fmiVersion="2.0"
  modelName="kite_plant"
  guid="{e594c56a-b8a0-4cc4-18d6-97be77803978}"
  description="Kinematic three-state kite (Eq. 1-3) on a tether of fixed length, with steering input delay, and optional turbulence, gusts, turning wind, sensor errors and steering dynamics"
  version="0.1.0"
  generationTool="kitefmu fmi2-cosim 0.1.0"
  variableNamingConvention="flat"
  numberOfEventIndicators="0">
  <CoSimulation
    modelIdentifier="kite_plant"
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
    <ScalarVariable name="u" valueReference="0" description="Steering input (difference of the steering lines&apos; lengths, normalised); acts tau later" causality="input" variability="continuous">
      <Real start="0" min="-1" max="1" unit="1"/>
    </ScalarVariable>
    <!-- index 2 -->
    <ScalarVariable name="L" valueReference="1" description="Tether length L (Eq. 1)" causality="parameter" variability="fixed" initial="exact">
      <Real start="25" min="1" max="2000" unit="m"/>
    </ScalarVariable>
    <!-- index 3 -->
    <ScalarVariable name="E" valueReference="2" description="Glide ratio E (Eq. 1a, 2)" causality="parameter" variability="fixed" initial="exact">
      <Real start="5" min="0.5" max="50" unit="1"/>
    </ScalarVariable>
    <!-- index 4 -->
    <ScalarVariable name="g" valueReference="3" description="Steering gain g (Eq. 1c): turn rate = airspeed * g * u" causality="parameter" variability="fixed" initial="exact">
      <Real start="1.2" min="0.001" max="100" unit="1/m"/>
    </ScalarVariable>
    <!-- index 5 -->
    <ScalarVariable name="w" valueReference="4" description="Wind speed w along e_x (Eq. 2)" causality="parameter" variability="fixed" initial="exact">
      <Real start="7" min="0" max="50" unit="m/s"/>
    </ScalarVariable>
    <!-- index 6 -->
    <ScalarVariable name="tau" valueReference="5" description="Input delay tau (Eq. 1c)" causality="parameter" variability="fixed" initial="exact">
      <Real start="0.18" min="0" max="5" unit="s"/>
    </ScalarVariable>
    <!-- index 7 -->
    <ScalarVariable name="theta0" valueReference="6" description="Initial theta: angle from the wind axis e_x" causality="parameter" variability="fixed" initial="exact">
      <Real start="0.4" min="0.01" max="1.56" unit="rad"/>
    </ScalarVariable>
    <!-- index 8 -->
    <ScalarVariable name="phi0" valueReference="7" description="Initial phi: angle of the tether&apos;s yz-projection from the vertical e_z" causality="parameter" variability="fixed" initial="exact">
      <Real start="0" min="-1.5" max="1.5" unit="rad"/>
    </ScalarVariable>
    <!-- index 9 -->
    <ScalarVariable name="psi0" valueReference="8" description="Initial heading psi (0: flying towards increasing theta)" causality="parameter" variability="fixed" initial="exact">
      <Real start="0" min="-3.141592653589793" max="3.141592653589793" unit="rad"/>
    </ScalarVariable>
    <!-- index 10 -->
    <ScalarVariable name="substeps" valueReference="9" description="RK4 sub-steps per communication step (more where the delay switches inside a step)" causality="parameter" variability="fixed" initial="exact">
      <Integer start="10" min="1" max="10000"/>
    </ScalarVariable>
    <!-- index 11 -->
    <ScalarVariable name="theta" valueReference="10" description="Angle from the wind axis e_x (Eq. 18)" causality="output" variability="continuous" initial="calculated">
      <Real unit="rad"/>
    </ScalarVariable>
    <!-- index 12 -->
    <ScalarVariable name="phi" valueReference="11" description="Angle of the tether&apos;s yz-projection from the vertical (Eq. 18)" causality="output" variability="continuous" initial="calculated">
      <Real unit="rad"/>
    </ScalarVariable>
    <!-- index 13 -->
    <ScalarVariable name="psi" valueReference="12" description="Heading psi, wrapped to (-pi, pi]" causality="output" variability="continuous" initial="calculated">
      <Real unit="rad"/>
    </ScalarVariable>
    <!-- index 14 -->
    <ScalarVariable name="psi_dot" valueReference="13" description="Turn rate, Eq. 1c with the delayed input that acts from this communication point on (for tau = 0: the input of the step just finished; outputs change only in fmi2DoStep)" causality="output" variability="continuous" initial="calculated">
      <Real unit="rad/s"/>
    </ScalarVariable>
    <!-- index 15 -->
    <ScalarVariable name="gamma" valueReference="14" description="Velocity angle, Eq. 3 as atan2(sin psi, cos psi - tan theta / E): from +theta towards -phi" causality="output" variability="continuous" initial="calculated">
      <Real unit="rad"/>
    </ScalarVariable>
    <!-- index 16 -->
    <ScalarVariable name="x" valueReference="15" description="Position along e_x (downwind), Eq. 18 times L" causality="output" variability="continuous" initial="calculated">
      <Real unit="m"/>
    </ScalarVariable>
    <!-- index 17 -->
    <ScalarVariable name="y" valueReference="16" description="Position along e_y, Eq. 18 times L" causality="output" variability="continuous" initial="calculated">
      <Real unit="m"/>
    </ScalarVariable>
    <!-- index 18 -->
    <ScalarVariable name="z" valueReference="17" description="Height along e_z (up), Eq. 18 times L" causality="output" variability="continuous" initial="calculated">
      <Real unit="m"/>
    </ScalarVariable>
    <!-- index 19 -->
    <ScalarVariable name="speed" valueReference="18" description="Kite speed over the sphere" causality="output" variability="continuous" initial="calculated">
      <Real unit="m/s"/>
    </ScalarVariable>
    <!-- index 20 -->
    <ScalarVariable name="crashed" valueReference="19" description="True once the kite touched the ground (z &lt;= 0) or left the model&apos;s domain" causality="output" variability="discrete" initial="calculated">
      <Boolean/>
    </ScalarVariable>
    <!-- index 21 -->
    <ScalarVariable name="u_delayed" valueReference="20" description="The delayed input u(t - tau) that acts from this communication point on (for tau = 0: the input of the step just finished)" causality="output" variability="continuous" initial="calculated">
      <Real unit="1"/>
    </ScalarVariable>
    <!-- index 22 -->
    <ScalarVariable name="seed" valueReference="21" description="Seed of every random process (turbulence, gusts, sensor noise): the same seed gives the same run" causality="parameter" variability="fixed" initial="exact">
      <Integer start="1" min="0" max="2147483647"/>
    </ScalarVariable>
    <!-- index 23 -->
    <ScalarVariable name="turbulence_intensity" valueReference="22" description="Standard deviation of the wind speed relative to w (Ornstein-Uhlenbeck turbulence; 0.1 = 10 %)" causality="parameter" variability="fixed" initial="exact">
      <Real start="0" min="0" max="1" unit="1"/>
    </ScalarVariable>
    <!-- index 24 -->
    <ScalarVariable name="turbulence_time_constant" valueReference="23" description="Correlation time of the turbulence" causality="parameter" variability="fixed" initial="exact">
      <Real start="2" min="0.01" max="1000" unit="s"/>
    </ScalarVariable>
    <!-- index 25 -->
    <ScalarVariable name="gust_amplitude" valueReference="24" description="Amplitude of 1-cos gusts relative to w (0: no gusts)" causality="parameter" variability="fixed" initial="exact">
      <Real start="0" min="0" max="2" unit="1"/>
    </ScalarVariable>
    <!-- index 26 -->
    <ScalarVariable name="gust_interval" valueReference="25" description="Mean time between gusts (Poisson)" causality="parameter" variability="fixed" initial="exact">
      <Real start="10" min="0.1" max="10000" unit="s"/>
    </ScalarVariable>
    <!-- index 27 -->
    <ScalarVariable name="gust_duration" valueReference="26" description="Length of a gust" causality="parameter" variability="fixed" initial="exact">
      <Real start="2" min="0.01" max="100" unit="s"/>
    </ScalarVariable>
    <!-- index 28 -->
    <ScalarVariable name="wind_direction_rate" valueReference="27" description="Rate at which the wind direction turns about e_z (the wind window rotates)" causality="parameter" variability="fixed" initial="exact">
      <Real start="0" min="-1" max="1" unit="rad/s"/>
    </ScalarVariable>
    <!-- index 29 -->
    <ScalarVariable name="noise_std" valueReference="28" description="Standard deviation of the Gaussian noise on theta_m and phi_m" causality="parameter" variability="fixed" initial="exact">
      <Real start="0" min="0" max="0.5" unit="rad"/>
    </ScalarVariable>
    <!-- index 30 -->
    <ScalarVariable name="noise_bias_theta" valueReference="29" description="Constant bias of theta_m" causality="parameter" variability="fixed" initial="exact">
      <Real start="0" min="-0.5" max="0.5" unit="rad"/>
    </ScalarVariable>
    <!-- index 31 -->
    <ScalarVariable name="noise_bias_phi" valueReference="30" description="Constant bias of phi_m" causality="parameter" variability="fixed" initial="exact">
      <Real start="0" min="-0.5" max="0.5" unit="rad"/>
    </ScalarVariable>
    <!-- index 32 -->
    <ScalarVariable name="encoder_resolution" valueReference="31" description="Quantisation step of theta_m and phi_m (0: none)" causality="parameter" variability="fixed" initial="exact">
      <Real start="0" min="0" max="0.1" unit="rad"/>
    </ScalarVariable>
    <!-- index 33 -->
    <ScalarVariable name="measurement_latency" valueReference="32" description="Age of theta_m and phi_m: the true angles this long ago" causality="parameter" variability="fixed" initial="exact">
      <Real start="0" min="0" max="1" unit="s"/>
    </ScalarVariable>
    <!-- index 34 -->
    <ScalarVariable name="steering_lag" valueReference="33" description="Time constant of the first-order lag from u(t - tau) to the effective steering (membrane inertia)" causality="parameter" variability="fixed" initial="exact">
      <Real start="0" min="0" max="5" unit="s"/>
    </ScalarVariable>
    <!-- index 35 -->
    <ScalarVariable name="steering_offset" valueReference="34" description="Offset added to the effective steering (trim error)" causality="parameter" variability="fixed" initial="exact">
      <Real start="0" min="-1" max="1" unit="1"/>
    </ScalarVariable>
    <!-- index 36 -->
    <ScalarVariable name="steering_asymmetry" valueReference="35" description="Positive steering acts (1 + a) times, negative (1 - a) times" causality="parameter" variability="fixed" initial="exact">
      <Real start="0" min="-0.9" max="0.9" unit="1"/>
    </ScalarVariable>
    <!-- index 37 -->
    <ScalarVariable name="steering_saturation" valueReference="36" description="Saturation s of the turn-rate law, s tanh(x / s) (0: linear)" causality="parameter" variability="fixed" initial="exact">
      <Real start="0" min="0" max="10" unit="1"/>
    </ScalarVariable>
    <!-- index 38 -->
    <ScalarVariable name="gain_airspeed_exponent" valueReference="37" description="The turn-rate gain is g (w_bar / (w E))^n: 0 keeps g constant" causality="parameter" variability="fixed" initial="exact">
      <Real start="0" min="-3" max="3" unit="1"/>
    </ScalarVariable>
    <!-- index 39 -->
    <ScalarVariable name="theta_m" valueReference="38" description="Measured theta: delayed by the latency, biased, noisy, quantised" causality="output" variability="continuous" initial="calculated">
      <Real unit="rad"/>
    </ScalarVariable>
    <!-- index 40 -->
    <ScalarVariable name="phi_m" valueReference="39" description="Measured phi: delayed by the latency, biased, noisy, quantised" causality="output" variability="continuous" initial="calculated">
      <Real unit="rad"/>
    </ScalarVariable>
    <!-- index 41 -->
    <ScalarVariable name="u_effective" valueReference="40" description="The effective steering after lag, asymmetry, offset and saturation" causality="output" variability="continuous" initial="calculated">
      <Real unit="1"/>
    </ScalarVariable>
    <!-- index 42 -->
    <ScalarVariable name="wind_speed" valueReference="41" description="The wind speed now (with turbulence and gusts)" causality="output" variability="continuous" initial="calculated">
      <Real unit="m/s"/>
    </ScalarVariable>
    <!-- index 43 -->
    <ScalarVariable name="wind_direction" valueReference="42" description="The wind direction now, from e_x about e_z" causality="output" variability="continuous" initial="calculated">
      <Real unit="rad"/>
    </ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="11" dependencies=""/>
      <Unknown index="12" dependencies=""/>
      <Unknown index="13" dependencies=""/>
      <Unknown index="14" dependencies=""/>
      <Unknown index="15" dependencies=""/>
      <Unknown index="16" dependencies=""/>
      <Unknown index="17" dependencies=""/>
      <Unknown index="18" dependencies=""/>
      <Unknown index="19" dependencies=""/>
      <Unknown index="20" dependencies=""/>
      <Unknown index="21" dependencies=""/>
      <Unknown index="39" dependencies=""/>
      <Unknown index="40" dependencies=""/>
      <Unknown index="41" dependencies=""/>
      <Unknown index="42" dependencies=""/>
      <Unknown index="43" dependencies=""/>
    </Outputs>
    <InitialUnknowns>
      <Unknown index="11" dependencies="7"/>
      <Unknown index="12" dependencies="8"/>
      <Unknown index="13" dependencies="9"/>
      <Unknown index="14" dependencies="1 2 3 4 5 7 9 22 23 35 36 37 38"/>
      <Unknown index="15" dependencies="3 7 9"/>
      <Unknown index="16" dependencies="2 7"/>
      <Unknown index="17" dependencies="2 7 8"/>
      <Unknown index="18" dependencies="2 7 8"/>
      <Unknown index="19" dependencies="2 3 5 7 9 22 23"/>
      <Unknown index="20" dependencies=""/>
      <Unknown index="21" dependencies="1"/>
      <Unknown index="39" dependencies="7 22 29 30 32"/>
      <Unknown index="40" dependencies="8 22 29 31 32"/>
      <Unknown index="41" dependencies="1 35 36 37"/>
      <Unknown index="42" dependencies="5 22 23"/>
      <Unknown index="43" dependencies=""/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>

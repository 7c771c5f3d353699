<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription
  fmiVersion="2.0"
  modelName="kite_plant_dynamic"
  guid="{89ae472a-c547-e750-5629-5b80eeeae330}"
  description="Inertial point-mass kite on a tether of fixed length: lift, drag, gravity, wind profile, roll steering with input delay"
  version="0.1.0"
  generationTool="kitefmu fmi2-cosim 0.1.0"
  variableNamingConvention="flat"
  numberOfEventIndicators="0">
  <CoSimulation
    modelIdentifier="kite_plant_dynamic"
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
    <Unit name="kg">
      <BaseUnit kg="1"/>
    </Unit>
    <Unit name="kg/m3">
      <BaseUnit kg="1" m="-3"/>
    </Unit>
    <Unit name="m">
      <BaseUnit m="1"/>
    </Unit>
    <Unit name="m/s">
      <BaseUnit m="1" s="-1"/>
    </Unit>
    <Unit name="m/s2">
      <BaseUnit m="1" s="-2"/>
    </Unit>
    <Unit name="m2">
      <BaseUnit m="2"/>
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
    <ScalarVariable name="u" valueReference="0" description="Steering input; rolls the lift vector tau later" causality="input" variability="continuous">
      <Real start="0" min="-1" max="1" unit="1"/>
    </ScalarVariable>
    <!-- index 2 -->
    <ScalarVariable name="L" valueReference="1" description="Tether length" causality="parameter" variability="fixed" initial="exact">
      <Real start="25" min="1" max="2000" unit="m"/>
    </ScalarVariable>
    <!-- index 3 -->
    <ScalarVariable name="mass" valueReference="2" description="Kite mass" causality="parameter" variability="fixed" initial="exact">
      <Real start="1" min="0.01" max="10000" unit="kg"/>
    </ScalarVariable>
    <!-- index 4 -->
    <ScalarVariable name="area" valueReference="3" description="Projected kite area" causality="parameter" variability="fixed" initial="exact">
      <Real start="3" min="0.01" max="10000" unit="m2"/>
    </ScalarVariable>
    <!-- index 5 -->
    <ScalarVariable name="c_l" valueReference="4" description="Lift coefficient" causality="parameter" variability="fixed" initial="exact">
      <Real start="0.8" min="0.01" max="3" unit="1"/>
    </ScalarVariable>
    <!-- index 6 -->
    <ScalarVariable name="E" valueReference="5" description="Lift-to-drag ratio" causality="parameter" variability="fixed" initial="exact">
      <Real start="5" min="0.5" max="50" unit="1"/>
    </ScalarVariable>
    <!-- index 7 -->
    <ScalarVariable name="g" valueReference="6" description="Steering gain: the roll gives the path a curvature g u" causality="parameter" variability="fixed" initial="exact">
      <Real start="1.2" min="0.001" max="100" unit="1/m"/>
    </ScalarVariable>
    <!-- index 8 -->
    <ScalarVariable name="rho" valueReference="7" description="Air density" causality="parameter" variability="fixed" initial="exact">
      <Real start="1.225" min="0.1" max="2" unit="kg/m3"/>
    </ScalarVariable>
    <!-- index 9 -->
    <ScalarVariable name="gravity" valueReference="8" description="Gravitational acceleration (0: none)" causality="parameter" variability="fixed" initial="exact">
      <Real start="9.81" min="0" max="30" unit="m/s2"/>
    </ScalarVariable>
    <!-- index 10 -->
    <ScalarVariable name="w" valueReference="9" description="Wind speed at the reference height, along e_x" causality="parameter" variability="fixed" initial="exact">
      <Real start="7" min="0" max="50" unit="m/s"/>
    </ScalarVariable>
    <!-- index 11 -->
    <ScalarVariable name="shear_exponent" valueReference="10" description="Exponent of the power-law wind profile w (z / z_ref)^alpha (0: uniform)" causality="parameter" variability="fixed" initial="exact">
      <Real start="0" min="0" max="1" unit="1"/>
    </ScalarVariable>
    <!-- index 12 -->
    <ScalarVariable name="reference_height" valueReference="11" description="Reference height z_ref of the wind profile" causality="parameter" variability="fixed" initial="exact">
      <Real start="10" min="0.1" max="1000" unit="m"/>
    </ScalarVariable>
    <!-- index 13 -->
    <ScalarVariable name="tau" valueReference="12" description="Input delay tau" causality="parameter" variability="fixed" initial="exact">
      <Real start="0.18" min="0" max="5" unit="s"/>
    </ScalarVariable>
    <!-- index 14 -->
    <ScalarVariable name="theta0" valueReference="13" description="Initial theta" causality="parameter" variability="fixed" initial="exact">
      <Real start="0.4" min="0.01" max="1.56" unit="rad"/>
    </ScalarVariable>
    <!-- index 15 -->
    <ScalarVariable name="phi0" valueReference="14" description="Initial phi" causality="parameter" variability="fixed" initial="exact">
      <Real start="0" min="-1.5" max="1.5" unit="rad"/>
    </ScalarVariable>
    <!-- index 16 -->
    <ScalarVariable name="psi0" valueReference="15" description="Initial velocity angle (the kite starts at the kinematic speed w E cos theta0)" causality="parameter" variability="fixed" initial="exact">
      <Real start="0" min="-3.141592653589793" max="3.141592653589793" unit="rad"/>
    </ScalarVariable>
    <!-- index 17 -->
    <ScalarVariable name="substeps" valueReference="16" description="RK4 sub-steps per communication step" causality="parameter" variability="fixed" initial="exact">
      <Integer start="20" min="1" max="10000"/>
    </ScalarVariable>
    <!-- index 18 -->
    <ScalarVariable name="theta" valueReference="17" description="Angle from the wind axis e_x (Eq. 18)" causality="output" variability="continuous" initial="calculated">
      <Real unit="rad"/>
    </ScalarVariable>
    <!-- index 19 -->
    <ScalarVariable name="phi" valueReference="18" description="Angle of the tether&apos;s yz-projection from the vertical (Eq. 18)" causality="output" variability="continuous" initial="calculated">
      <Real unit="rad"/>
    </ScalarVariable>
    <!-- index 20 -->
    <ScalarVariable name="psi" valueReference="19" description="Heading of the nose: into the tangential apparent wind" causality="output" variability="continuous" initial="calculated">
      <Real unit="rad"/>
    </ScalarVariable>
    <!-- index 21 -->
    <ScalarVariable name="psi_dot" valueReference="20" description="Rate of the heading" causality="output" variability="continuous" initial="calculated">
      <Real unit="rad/s"/>
    </ScalarVariable>
    <!-- index 22 -->
    <ScalarVariable name="gamma" valueReference="21" description="Velocity angle, from +theta towards -phi (Eq. 3&apos;s convention)" causality="output" variability="continuous" initial="calculated">
      <Real unit="rad"/>
    </ScalarVariable>
    <!-- index 23 -->
    <ScalarVariable name="x" valueReference="22" description="Position along e_x (downwind)" causality="output" variability="continuous" initial="calculated">
      <Real unit="m"/>
    </ScalarVariable>
    <!-- index 24 -->
    <ScalarVariable name="y" valueReference="23" description="Position along e_y" causality="output" variability="continuous" initial="calculated">
      <Real unit="m"/>
    </ScalarVariable>
    <!-- index 25 -->
    <ScalarVariable name="z" valueReference="24" description="Height" causality="output" variability="continuous" initial="calculated">
      <Real unit="m"/>
    </ScalarVariable>
    <!-- index 26 -->
    <ScalarVariable name="speed" valueReference="25" description="Kite speed" causality="output" variability="continuous" initial="calculated">
      <Real unit="m/s"/>
    </ScalarVariable>
    <!-- index 27 -->
    <ScalarVariable name="crashed" valueReference="26" description="True once the kite touched the ground or left the domain" causality="output" variability="discrete" initial="calculated">
      <Boolean/>
    </ScalarVariable>
    <!-- index 28 -->
    <ScalarVariable name="u_delayed" valueReference="27" description="The delayed input that acts from this communication point on" causality="output" variability="continuous" initial="calculated">
      <Real unit="1"/>
    </ScalarVariable>
    <!-- index 29 -->
    <ScalarVariable name="theta_m" valueReference="28" description="Measured theta (exact)" causality="output" variability="continuous" initial="calculated">
      <Real unit="rad"/>
    </ScalarVariable>
    <!-- index 30 -->
    <ScalarVariable name="phi_m" valueReference="29" description="Measured phi (exact)" causality="output" variability="continuous" initial="calculated">
      <Real unit="rad"/>
    </ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="18" dependencies=""/>
      <Unknown index="19" dependencies=""/>
      <Unknown index="20" dependencies=""/>
      <Unknown index="21" dependencies=""/>
      <Unknown index="22" dependencies=""/>
      <Unknown index="23" dependencies=""/>
      <Unknown index="24" dependencies=""/>
      <Unknown index="25" dependencies=""/>
      <Unknown index="26" dependencies=""/>
      <Unknown index="27" dependencies=""/>
      <Unknown index="28" dependencies=""/>
      <Unknown index="29" dependencies=""/>
      <Unknown index="30" dependencies=""/>
    </Outputs>
    <InitialUnknowns>
      <Unknown index="18" dependencies="14"/>
      <Unknown index="19" dependencies="15"/>
      <Unknown index="20" dependencies="2 6 10 11 12 14 15 16"/>
      <Unknown index="21" dependencies="1 2 3 4 5 6 7 8 9 10 11 12 14 15 16"/>
      <Unknown index="22" dependencies="6 10 14 15 16"/>
      <Unknown index="23" dependencies="2 14"/>
      <Unknown index="24" dependencies="2 14 15"/>
      <Unknown index="25" dependencies="2 14 15"/>
      <Unknown index="26" dependencies="2 6 10 14 15 16"/>
      <Unknown index="27" dependencies=""/>
      <Unknown index="28" dependencies="1"/>
      <Unknown index="29" dependencies="14"/>
      <Unknown index="30" dependencies="15"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>

<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription
  fmiVersion="2.0"
  modelName="kite_plant"
  guid="{73a71600-86a0-10b9-85ef-1056c4b586e6}"
  description="Kinematic three-state kite (Eq. 1-3) on a tether of fixed length, with steering input delay"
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
    </Unit>
    <Unit name="rad/s">
      <BaseUnit rad="1" s="-1"/>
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
      <Real start="0" min="-1" max="1"/>
    </ScalarVariable>
    <!-- index 2 -->
    <ScalarVariable name="L" valueReference="1" description="Tether length L (Eq. 1)" causality="parameter" variability="fixed" initial="exact">
      <Real start="25" min="1" max="2000" unit="m"/>
    </ScalarVariable>
    <!-- index 3 -->
    <ScalarVariable name="E" valueReference="2" description="Glide ratio E (Eq. 1a, 2)" causality="parameter" variability="fixed" initial="exact">
      <Real start="5" min="0.5" max="50"/>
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
      <Real/>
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
    </Outputs>
    <InitialUnknowns>
      <Unknown index="11"/>
      <Unknown index="12"/>
      <Unknown index="13"/>
      <Unknown index="14"/>
      <Unknown index="15"/>
      <Unknown index="16"/>
      <Unknown index="17"/>
      <Unknown index="18"/>
      <Unknown index="19"/>
      <Unknown index="20"/>
      <Unknown index="21"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>

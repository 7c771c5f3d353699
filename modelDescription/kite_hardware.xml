<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription
  fmiVersion="2.0"
  modelName="kite_hardware"
  guid="{608d3b2a-a384-d100-8c20-5d9cc084e0b0}"
  description="Hardware adapter: the ground station&apos;s steering motor and line-angle encoders over a serial link"
  version="0.1.0"
  generationTool="kitefmu fmi2-cosim 0.1.0"
  variableNamingConvention="flat"
  numberOfEventIndicators="0">
  <CoSimulation
    modelIdentifier="kite_hardware"
    needsExecutionTool="false"
    canHandleVariableCommunicationStepSize="true"
    canInterpolateInputs="false"
    maxOutputDerivativeOrder="0"
    canRunAsynchronuously="false"
    canBeInstantiatedOnlyOncePerProcess="false"
    canNotUseMemoryManagementFunctions="true"
    canGetAndSetFMUstate="false"
    canSerializeFMUstate="false"
    providesDirectionalDerivative="false"/>
  <UnitDefinitions>
    <Unit name="1">
      <BaseUnit/>
    </Unit>
    <Unit name="rad">
      <BaseUnit rad="1"/>
      <DisplayUnit name="deg" factor="57.29577951308232"/>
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
    <ScalarVariable name="u" valueReference="0" description="Steering command sent to the device each step (it clamps and rate-limits it)" causality="input" variability="continuous">
      <Real start="0" min="-1" max="1" unit="1"/>
    </ScalarVariable>
    <!-- index 2 -->
    <ScalarVariable name="arm" valueReference="1" description="Arm the steering motor; false: the device holds neutral" causality="input" variability="discrete">
      <Boolean start="true"/>
    </ScalarVariable>
    <!-- index 3 -->
    <ScalarVariable name="port" valueReference="2" description="Serial port of the ground station, e.g. /dev/ttyUSB0 or /dev/serial/by-id/..." causality="parameter" variability="fixed" initial="exact">
      <String start="/dev/ttyUSB0"/>
    </ScalarVariable>
    <!-- index 4 -->
    <ScalarVariable name="baud" valueReference="3" description="Baud rate" causality="parameter" variability="fixed" initial="exact">
      <Integer start="115200" min="1200" max="4000000"/>
    </ScalarVariable>
    <!-- index 5 -->
    <ScalarVariable name="link_timeout" valueReference="4" description="The link is lost when the newest trusted state is older than this (by the device&apos;s clock) or the device has applied none of the commands sent for this long: checked inside long steps too, the step fails at once, steering neutral and disarmed" causality="parameter" variability="fixed" initial="exact">
      <Real start="0.5" min="0.01" max="60" unit="s"/>
    </ScalarVariable>
    <!-- index 6 -->
    <ScalarVariable name="stale_after" valueReference="5" description="A step warns (fmi2Warning) when the newest trusted state is older than this, or the device has not applied the commands of this long" causality="parameter" variability="fixed" initial="exact">
      <Real start="0.05" min="0.001" max="60" unit="s"/>
    </ScalarVariable>
    <!-- index 7 -->
    <ScalarVariable name="handshake_timeout" valueReference="6" description="Time the device has to answer the handshake and send its first state" causality="parameter" variability="fixed" initial="exact">
      <Real start="1" min="0.01" max="60" unit="s"/>
    </ScalarVariable>
    <!-- index 8 -->
    <ScalarVariable name="theta_offset" valueReference="7" description="Encoder calibration: theta = theta_sign (angle_1 - theta_offset)" causality="parameter" variability="fixed" initial="exact">
      <Real start="0" min="-7" max="7" unit="rad"/>
    </ScalarVariable>
    <!-- index 9 -->
    <ScalarVariable name="theta_sign" valueReference="8" description="Encoder calibration: +1 or -1, the sign of the first line angle" causality="parameter" variability="fixed" initial="exact">
      <Integer start="1" min="-1" max="1"/>
    </ScalarVariable>
    <!-- index 10 -->
    <ScalarVariable name="phi_offset" valueReference="9" description="Encoder calibration: phi = phi_sign (angle_2 - phi_offset)" causality="parameter" variability="fixed" initial="exact">
      <Real start="0" min="-7" max="7" unit="rad"/>
    </ScalarVariable>
    <!-- index 11 -->
    <ScalarVariable name="phi_sign" valueReference="10" description="Encoder calibration: +1 or -1, the sign of the second line angle" causality="parameter" variability="fixed" initial="exact">
      <Integer start="1" min="-1" max="1"/>
    </ScalarVariable>
    <!-- index 12 -->
    <ScalarVariable name="real_time" valueReference="11" description="Pace fmi2DoStep to the wall clock: a step from t by h returns at t + h (false: return at once with the newest state)" causality="parameter" variability="fixed" initial="exact">
      <Boolean start="true"/>
    </ScalarVariable>
    <!-- index 13 -->
    <ScalarVariable name="theta" valueReference="12" description="Calibrated first line angle (Eq. 18) of the newest trusted state" causality="output" variability="continuous" initial="calculated">
      <Real unit="rad"/>
    </ScalarVariable>
    <!-- index 14 -->
    <ScalarVariable name="phi" valueReference="13" description="Calibrated second line angle (Eq. 18) of the newest trusted state" causality="output" variability="continuous" initial="calculated">
      <Real unit="rad"/>
    </ScalarVariable>
    <!-- index 15 -->
    <ScalarVariable name="motor_position" valueReference="14" description="Steering motor position reported by the device [-1, 1]" causality="output" variability="continuous" initial="calculated">
      <Real unit="1"/>
    </ScalarVariable>
    <!-- index 16 -->
    <ScalarVariable name="u_applied" valueReference="15" description="The u the device reports it applied, after its clamp and rate limit" causality="output" variability="continuous" initial="calculated">
      <Real unit="1"/>
    </ScalarVariable>
    <!-- index 17 -->
    <ScalarVariable name="link_ok" valueReference="16" description="The newest trusted state is at most stale_after old by the device&apos;s clock, the device applies the commands, and the port works" causality="output" variability="discrete" initial="calculated">
      <Boolean/>
    </ScalarVariable>
    <!-- index 18 -->
    <ScalarVariable name="state_age" valueReference="17" description="Age of the newest trusted state when the step ended, by the device&apos;s clock (at least the time since it arrived)" causality="output" variability="continuous" initial="calculated">
      <Real unit="s"/>
    </ScalarVariable>
    <!-- index 19 -->
    <ScalarVariable name="failsafe" valueReference="18" description="The device&apos;s watchdog fired: neutral steering, latched until a fresh armed command" causality="output" variability="discrete" initial="calculated">
      <Boolean/>
    </ScalarVariable>
    <!-- index 20 -->
    <ScalarVariable name="bad_frames" valueReference="19" description="Frames from the device that failed to decode (noise, CRC, version, length) or were refused (implausible values, a repeated or older state, a clock that stood still or jumped)" causality="output" variability="discrete" initial="calculated">
      <Integer/>
    </ScalarVariable>
    <!-- index 21 -->
    <ScalarVariable name="device_bad_frames" valueReference="20" description="Frames from the host that the device reports it dropped" causality="output" variability="discrete" initial="calculated">
      <Integer/>
    </ScalarVariable>
    <!-- index 22 -->
    <ScalarVariable name="armed" valueReference="21" description="The device reports the motor armed" causality="output" variability="discrete" initial="calculated">
      <Boolean/>
    </ScalarVariable>
    <!-- index 23 -->
    <ScalarVariable name="encoder_fault" valueReference="22" description="The device reports an encoder fault (theta and phi hold the last trusted values)" causality="output" variability="discrete" initial="calculated">
      <Boolean/>
    </ScalarVariable>
    <!-- index 24 -->
    <ScalarVariable name="overruns" valueReference="23" description="With real_time: steps that started after their end was due" causality="output" variability="discrete" initial="calculated">
      <Integer/>
    </ScalarVariable>
    <!-- index 25 -->
    <ScalarVariable name="device_time" valueReference="24" description="The device&apos;s clock in the newest state" causality="output" variability="continuous" initial="calculated">
      <Real unit="s"/>
    </ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="13" dependencies=""/>
      <Unknown index="14" dependencies=""/>
      <Unknown index="15" dependencies=""/>
      <Unknown index="16" dependencies=""/>
      <Unknown index="17" dependencies=""/>
      <Unknown index="18" dependencies=""/>
      <Unknown index="19" dependencies=""/>
      <Unknown index="20" dependencies=""/>
      <Unknown index="21" dependencies=""/>
      <Unknown index="22" dependencies=""/>
      <Unknown index="23" dependencies=""/>
      <Unknown index="24" dependencies=""/>
      <Unknown index="25" dependencies=""/>
    </Outputs>
    <InitialUnknowns>
      <Unknown index="13" dependencies=""/>
      <Unknown index="14" dependencies=""/>
      <Unknown index="15" dependencies=""/>
      <Unknown index="16" dependencies=""/>
      <Unknown index="17" dependencies=""/>
      <Unknown index="18" dependencies=""/>
      <Unknown index="19" dependencies=""/>
      <Unknown index="20" dependencies=""/>
      <Unknown index="21" dependencies=""/>
      <Unknown index="22" dependencies=""/>
      <Unknown index="23" dependencies=""/>
      <Unknown index="24" dependencies=""/>
      <Unknown index="25" dependencies=""/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>

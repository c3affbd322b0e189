<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription
  fmiVersion="2.0"
  modelName="Oscillator"
  guid="{3f0b6c1e-52a4-4d7e-9c61-0a8e5b7d2f94}"
  description="Undamped harmonic oscillator per unit mass driven by an acceleration: dx/dt = v, dv/dt = f - omega^2 x"
  generationTool="cosim fmus/framework"
  variableNamingConvention="structured"
  numberOfEventIndicators="0">

  <CoSimulation
    modelIdentifier="oscillator"
    needsExecutionTool="false"
    canHandleVariableCommunicationStepSize="true"
    canInterpolateInputs="false"
    maxOutputDerivativeOrder="0"
    canRunAsynchronuously="false"
    canBeInstantiatedOnlyOncePerProcess="false"
    canNotUseMemoryManagementFunctions="false"
    canGetAndSetFMUstate="true"
    canSerializeFMUstate="true"
    providesDirectionalDerivative="false"/>

  <UnitDefinitions>
    <Unit name="m"><BaseUnit m="1"/></Unit>
    <Unit name="m/s"><BaseUnit m="1" s="-1"/></Unit>
    <Unit name="m/s2"><BaseUnit m="1" s="-2"/></Unit>
    <Unit name="rad/s"><BaseUnit s="-1" rad="1"/></Unit>
  </UnitDefinitions>

  <DefaultExperiment startTime="0" stopTime="2" stepSize="0.01"/>

  <ModelVariables>
    <!-- 1 --><ScalarVariable name="f" valueReference="0" causality="input" variability="continuous"
        description="driving acceleration (force per unit mass)"><Real unit="m/s2" start="0.0"/></ScalarVariable>
    <!-- 2 --><ScalarVariable name="x" valueReference="1" causality="output" variability="continuous"
        initial="calculated" description="position"><Real unit="m"/></ScalarVariable>
    <!-- 3 --><ScalarVariable name="v" valueReference="2" causality="output" variability="continuous"
        initial="calculated" description="velocity"><Real unit="m/s"/></ScalarVariable>
    <!-- 4 --><ScalarVariable name="omega" valueReference="3" causality="parameter" variability="fixed"
        initial="exact" description="natural angular frequency"><Real unit="rad/s" start="6.283185307179586" min="0.0"/></ScalarVariable>
    <!-- 5 --><ScalarVariable name="x0" valueReference="4" causality="parameter" variability="fixed"
        initial="exact" description="initial position"><Real unit="m" start="1.0"/></ScalarVariable>
    <!-- 6 --><ScalarVariable name="v0" valueReference="5" causality="parameter" variability="fixed"
        initial="exact" description="initial velocity"><Real unit="m/s" start="0.0"/></ScalarVariable>
    <!-- 7 --><ScalarVariable name="crossings" valueReference="6" causality="output" variability="discrete"
        initial="calculated" description="zero crossings of x so far"><Integer/></ScalarVariable>
  </ModelVariables>

  <ModelStructure>
    <Outputs>
      <Unknown index="2" dependencies=""/>
      <Unknown index="3" dependencies=""/>
      <Unknown index="7" dependencies=""/>
    </Outputs>
    <InitialUnknowns>
      <Unknown index="2"/>
      <Unknown index="3"/>
      <Unknown index="7"/>
    </InitialUnknowns>
  </ModelStructure>

</fmiModelDescription>

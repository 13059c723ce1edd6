<?xml version="1.0" encoding="UTF-8"?>
<!-- The interface of PkmFlex.fmu: the single source of truth. build.rs turns it into the Rust variable table (src/fmi/variables.rs); keep FMU.md names. -->
<fmiModelDescription
  fmiVersion="2.0"
  modelName="PkmFlex"
  guid="{6f1d2a4e-5b37-4c8e-9a61-3e0c7d2b9f15}"
  description="Vibration model of the 3-PPRS meso-milling parallel-kinematic machine tool with flexible links (Mahmoodi, Mills, Benhabib 2015)"
  author="PKM-Flex"
  version="0.1.0"
  license="MIT"
  generationTool="PKM-Flex 0.1.0 (Rust)"
  generationDateAndTime="2026-11-02T12:00:00Z"
  variableNamingConvention="structured">
  <CoSimulation
    modelIdentifier="PkmFlex"
    needsExecutionTool="false"
    canHandleVariableCommunicationStepSize="true"
    canInterpolateInputs="true"
    maxOutputDerivativeOrder="0"
    canRunAsynchronuously="false"
    canBeInstantiatedOnlyOncePerProcess="false"
    canNotUseMemoryManagementFunctions="true"
    canGetAndSetFMUstate="true"
    canSerializeFMUstate="true"
    providesDirectionalDerivative="false"/>
  <UnitDefinitions>
    <Unit name="m">
      <BaseUnit m="1"/>
    </Unit>
    <Unit name="m/s">
      <BaseUnit m="1" s="-1"/>
    </Unit>
    <Unit name="m/s2">
      <BaseUnit m="1" s="-2"/>
    </Unit>
    <Unit name="rad">
      <BaseUnit rad="1"/>
      <DisplayUnit name="deg" factor="57.29577951308232"/>
    </Unit>
    <Unit name="rad/s">
      <BaseUnit s="-1" rad="1"/>
      <DisplayUnit name="deg/s" factor="57.29577951308232"/>
    </Unit>
    <Unit name="N">
      <BaseUnit kg="1" m="1" s="-2"/>
    </Unit>
    <Unit name="J">
      <BaseUnit kg="1" m="2" s="-2"/>
    </Unit>
    <Unit name="kg">
      <BaseUnit kg="1"/>
    </Unit>
    <Unit name="Pa">
      <BaseUnit kg="1" m="-1" s="-2"/>
    </Unit>
    <Unit name="kg/m3">
      <BaseUnit kg="1" m="-3"/>
    </Unit>
    <Unit name="kg.m2">
      <BaseUnit kg="1" m="2"/>
    </Unit>
    <Unit name="s">
      <BaseUnit s="1"/>
    </Unit>
    <Unit name="Hz">
      <BaseUnit s="-1"/>
    </Unit>
    <Unit name="N.m/rad">
      <BaseUnit kg="1" m="2" s="-2" rad="-1"/>
    </Unit>
    <Unit name="N.m.s/rad">
      <BaseUnit kg="1" m="2" s="-1" rad="-1"/>
    </Unit>
    <Unit name="N/m">
      <BaseUnit kg="1" s="-2"/>
    </Unit>
    <Unit name="N.s/m">
      <BaseUnit kg="1" s="-1"/>
    </Unit>
    <Unit name="1"/>
  </UnitDefinitions>
  <LogCategories>
    <Category name="logEvents" description="Lifecycle: instantiation, initialization, parameters, termination, reset"/>
    <Category name="logStatusWarning" description="Warnings"/>
    <Category name="logStatusError" description="Errors: illegal call sequences, invalid values, integrator failures"/>
    <Category name="logAll" description="Every call, including each fmi2DoStep with its integrator statistics"/>
  </LogCategories>
  <DefaultExperiment startTime="0.0" stopTime="0.05" stepSize="1e-05" tolerance="1e-06"/>
  <ModelVariables>
    <!-- 1 -->
    <ScalarVariable name="F_theta[1]" valueReference="0" description="Tangential force of circular actuator 1 at radius base.R" causality="input" variability="continuous">
      <Real unit="N" start="0.0" min="-1000000.0" max="1000000.0"/>
    </ScalarVariable>
    <!-- 2 -->
    <ScalarVariable name="F_theta[2]" valueReference="1" description="Tangential force of circular actuator 2 at radius base.R" causality="input" variability="continuous">
      <Real unit="N" start="0.0" min="-1000000.0" max="1000000.0"/>
    </ScalarVariable>
    <!-- 3 -->
    <ScalarVariable name="F_theta[3]" valueReference="2" description="Tangential force of circular actuator 3 at radius base.R" causality="input" variability="continuous">
      <Real unit="N" start="0.0" min="-1000000.0" max="1000000.0"/>
    </ScalarVariable>
    <!-- 4 -->
    <ScalarVariable name="F_d[1]" valueReference="3" description="Force of vertical actuator 1" causality="input" variability="continuous">
      <Real unit="N" start="0.0" min="-1000000.0" max="1000000.0"/>
    </ScalarVariable>
    <!-- 5 -->
    <ScalarVariable name="F_d[2]" valueReference="4" description="Force of vertical actuator 2" causality="input" variability="continuous">
      <Real unit="N" start="0.0" min="-1000000.0" max="1000000.0"/>
    </ScalarVariable>
    <!-- 6 -->
    <ScalarVariable name="F_d[3]" valueReference="5" description="Force of vertical actuator 3" causality="input" variability="continuous">
      <Real unit="N" start="0.0" min="-1000000.0" max="1000000.0"/>
    </ScalarVariable>
    <!-- 7 -->
    <ScalarVariable name="F_tool[1]" valueReference="6" description="Cutting load on the tooltip, x component in frame O" causality="input" variability="continuous">
      <Real unit="N" start="0.0" min="-1000000.0" max="1000000.0"/>
    </ScalarVariable>
    <!-- 8 -->
    <ScalarVariable name="F_tool[2]" valueReference="7" description="Cutting load on the tooltip, y component in frame O" causality="input" variability="continuous">
      <Real unit="N" start="0.0" min="-1000000.0" max="1000000.0"/>
    </ScalarVariable>
    <!-- 9 -->
    <ScalarVariable name="F_tool[3]" valueReference="8" description="Cutting load on the tooltip, z component in frame O" causality="input" variability="continuous">
      <Real unit="N" start="0.0" min="-1000000.0" max="1000000.0"/>
    </ScalarVariable>
    <!-- 10 -->
    <ScalarVariable name="tool.r[1]" valueReference="9" description="Tooltip position in frame O (rigid + elastic), x" causality="output" variability="continuous">
      <Real unit="m"/>
    </ScalarVariable>
    <!-- 11 -->
    <ScalarVariable name="tool.r[2]" valueReference="10" description="Tooltip position in frame O (rigid + elastic), y" causality="output" variability="continuous">
      <Real unit="m"/>
    </ScalarVariable>
    <!-- 12 -->
    <ScalarVariable name="tool.r[3]" valueReference="11" description="Tooltip position in frame O (rigid + elastic), z" causality="output" variability="continuous">
      <Real unit="m"/>
    </ScalarVariable>
    <!-- 13 -->
    <ScalarVariable name="tool.dr[1]" valueReference="12" description="Elastic tooltip displacement: tool.r minus the tooltip of rigid links at the same q_a, x" causality="output" variability="continuous">
      <Real unit="m"/>
    </ScalarVariable>
    <!-- 14 -->
    <ScalarVariable name="tool.dr[2]" valueReference="13" description="Elastic tooltip displacement: tool.r minus the tooltip of rigid links at the same q_a, y" causality="output" variability="continuous">
      <Real unit="m"/>
    </ScalarVariable>
    <!-- 15 -->
    <ScalarVariable name="tool.dr[3]" valueReference="14" description="Elastic tooltip displacement: tool.r minus the tooltip of rigid links at the same q_a, z" causality="output" variability="continuous">
      <Real unit="m"/>
    </ScalarVariable>
    <!-- 16 -->
    <ScalarVariable name="tool.v[1]" valueReference="15" description="Tooltip velocity in frame O, x" causality="output" variability="continuous">
      <Real unit="m/s"/>
    </ScalarVariable>
    <!-- 17 -->
    <ScalarVariable name="tool.v[2]" valueReference="16" description="Tooltip velocity in frame O, y" causality="output" variability="continuous">
      <Real unit="m/s"/>
    </ScalarVariable>
    <!-- 18 -->
    <ScalarVariable name="tool.v[3]" valueReference="17" description="Tooltip velocity in frame O, z" causality="output" variability="continuous">
      <Real unit="m/s"/>
    </ScalarVariable>
    <!-- 19 -->
    <ScalarVariable name="tool.a[1]" valueReference="18" description="Tooltip acceleration in frame O, x" causality="output" variability="continuous">
      <Real unit="m/s2"/>
    </ScalarVariable>
    <!-- 20 -->
    <ScalarVariable name="tool.a[2]" valueReference="19" description="Tooltip acceleration in frame O, y" causality="output" variability="continuous">
      <Real unit="m/s2"/>
    </ScalarVariable>
    <!-- 21 -->
    <ScalarVariable name="tool.a[3]" valueReference="20" description="Tooltip acceleration in frame O, z" causality="output" variability="continuous">
      <Real unit="m/s2"/>
    </ScalarVariable>
    <!-- 22 -->
    <ScalarVariable name="theta[1]" valueReference="21" description="Angle of circular actuator 1 on the base circle" causality="output" variability="continuous">
      <Real unit="rad" displayUnit="deg"/>
    </ScalarVariable>
    <!-- 23 -->
    <ScalarVariable name="theta[2]" valueReference="22" description="Angle of circular actuator 2 on the base circle" causality="output" variability="continuous">
      <Real unit="rad" displayUnit="deg"/>
    </ScalarVariable>
    <!-- 24 -->
    <ScalarVariable name="theta[3]" valueReference="23" description="Angle of circular actuator 3 on the base circle" causality="output" variability="continuous">
      <Real unit="rad" displayUnit="deg"/>
    </ScalarVariable>
    <!-- 25 -->
    <ScalarVariable name="d[1]" valueReference="24" description="Height of vertical actuator (slider) 1 on its column" causality="output" variability="continuous">
      <Real unit="m"/>
    </ScalarVariable>
    <!-- 26 -->
    <ScalarVariable name="d[2]" valueReference="25" description="Height of vertical actuator (slider) 2 on its column" causality="output" variability="continuous">
      <Real unit="m"/>
    </ScalarVariable>
    <!-- 27 -->
    <ScalarVariable name="d[3]" valueReference="26" description="Height of vertical actuator (slider) 3 on its column" causality="output" variability="continuous">
      <Real unit="m"/>
    </ScalarVariable>
    <!-- 28 -->
    <ScalarVariable name="theta_dot[1]" valueReference="27" description="Angular speed of circular actuator 1" causality="output" variability="continuous">
      <Real unit="rad/s" displayUnit="deg/s"/>
    </ScalarVariable>
    <!-- 29 -->
    <ScalarVariable name="theta_dot[2]" valueReference="28" description="Angular speed of circular actuator 2" causality="output" variability="continuous">
      <Real unit="rad/s" displayUnit="deg/s"/>
    </ScalarVariable>
    <!-- 30 -->
    <ScalarVariable name="theta_dot[3]" valueReference="29" description="Angular speed of circular actuator 3" causality="output" variability="continuous">
      <Real unit="rad/s" displayUnit="deg/s"/>
    </ScalarVariable>
    <!-- 31 -->
    <ScalarVariable name="d_dot[1]" valueReference="30" description="Speed of vertical actuator 1" causality="output" variability="continuous">
      <Real unit="m/s"/>
    </ScalarVariable>
    <!-- 32 -->
    <ScalarVariable name="d_dot[2]" valueReference="31" description="Speed of vertical actuator 2" causality="output" variability="continuous">
      <Real unit="m/s"/>
    </ScalarVariable>
    <!-- 33 -->
    <ScalarVariable name="d_dot[3]" valueReference="32" description="Speed of vertical actuator 3" causality="output" variability="continuous">
      <Real unit="m/s"/>
    </ScalarVariable>
    <!-- 34 -->
    <ScalarVariable name="phi[1]" valueReference="33" description="Passive revolute angle of link 1" causality="output" variability="continuous">
      <Real unit="rad" displayUnit="deg"/>
    </ScalarVariable>
    <!-- 35 -->
    <ScalarVariable name="phi[2]" valueReference="34" description="Passive revolute angle of link 2" causality="output" variability="continuous">
      <Real unit="rad" displayUnit="deg"/>
    </ScalarVariable>
    <!-- 36 -->
    <ScalarVariable name="phi[3]" valueReference="35" description="Passive revolute angle of link 3" causality="output" variability="continuous">
      <Real unit="rad" displayUnit="deg"/>
    </ScalarVariable>
    <!-- 37 -->
    <ScalarVariable name="platform.r[1]" valueReference="36" description="Platform centre in frame O, x" causality="output" variability="continuous">
      <Real unit="m"/>
    </ScalarVariable>
    <!-- 38 -->
    <ScalarVariable name="platform.r[2]" valueReference="37" description="Platform centre in frame O, y" causality="output" variability="continuous">
      <Real unit="m"/>
    </ScalarVariable>
    <!-- 39 -->
    <ScalarVariable name="platform.r[3]" valueReference="38" description="Platform centre in frame O, z" causality="output" variability="continuous">
      <Real unit="m"/>
    </ScalarVariable>
    <!-- 40 -->
    <ScalarVariable name="platform.angles[1]" valueReference="39" description="Platform orientation, Cardan angle alpha (about x), R = Rz(gamma) Ry(beta) Rx(alpha)" causality="output" variability="continuous">
      <Real unit="rad" displayUnit="deg"/>
    </ScalarVariable>
    <!-- 41 -->
    <ScalarVariable name="platform.angles[2]" valueReference="40" description="Platform orientation, Cardan angle beta (about y), R = Rz(gamma) Ry(beta) Rx(alpha)" causality="output" variability="continuous">
      <Real unit="rad" displayUnit="deg"/>
    </ScalarVariable>
    <!-- 42 -->
    <ScalarVariable name="platform.angles[3]" valueReference="41" description="Platform orientation, Cardan angle gamma (about z), R = Rz(gamma) Ry(beta) Rx(alpha)" causality="output" variability="continuous">
      <Real unit="rad" displayUnit="deg"/>
    </ScalarVariable>
    <!-- 43 -->
    <ScalarVariable name="energy.total" valueReference="42" description="Total mechanical energy (kinetic + potential)" causality="output" variability="continuous">
      <Real unit="J"/>
    </ScalarVariable>
    <!-- 44 -->
    <ScalarVariable name="energy.kinetic" valueReference="43" description="Kinetic energy 1/2 u^T M_s u" causality="output" variability="continuous">
      <Real unit="J"/>
    </ScalarVariable>
    <!-- 45 -->
    <ScalarVariable name="energy.potential" valueReference="44" description="Potential energy: strain + gravity (z = 0 at the base plane) + servo spring - tau_g^T (q_a - q0)" causality="output" variability="continuous">
      <Real unit="J"/>
    </ScalarVariable>
    <!-- 46 -->
    <ScalarVariable name="link.D_outer" valueReference="45" description="Outer diameter of the link tube" causality="parameter" variability="fixed">
      <Real unit="m" start="0.016"/>
    </ScalarVariable>
    <!-- 47 -->
    <ScalarVariable name="link.D_inner" valueReference="46" description="Inner diameter of the link tube (0: solid rod)" causality="parameter" variability="fixed">
      <Real unit="m" start="0.012"/>
    </ScalarVariable>
    <!-- 48 -->
    <ScalarVariable name="link.L" valueReference="47" description="Link length" causality="parameter" variability="fixed">
      <Real unit="m" start="0.23"/>
    </ScalarVariable>
    <!-- 49 -->
    <ScalarVariable name="link.E" valueReference="48" description="Young's modulus of the links" causality="parameter" variability="fixed">
      <Real unit="Pa" start="205000000000.0"/>
    </ScalarVariable>
    <!-- 50 -->
    <ScalarVariable name="link.rho" valueReference="49" description="Density of the links" causality="parameter" variability="fixed">
      <Real unit="kg/m3" start="7850.0"/>
    </ScalarVariable>
    <!-- 51 -->
    <ScalarVariable name="base.R" valueReference="50" description="Radius of the base circle of the circular actuators" causality="parameter" variability="fixed">
      <Real unit="m" start="0.15"/>
    </ScalarVariable>
    <!-- 52 -->
    <ScalarVariable name="platform.R" valueReference="51" description="Radius of the platform joint circle" causality="parameter" variability="fixed">
      <Real unit="m" start="0.0225"/>
    </ScalarVariable>
    <!-- 53 -->
    <ScalarVariable name="platform.thickness" valueReference="52" description="Platform thickness (for its inertia)" causality="parameter" variability="fixed">
      <Real unit="m" start="0.0225"/>
    </ScalarVariable>
    <!-- 54 -->
    <ScalarVariable name="tool.L" valueReference="53" description="Distance from the platform centre down to the tooltip" causality="parameter" variability="fixed">
      <Real unit="m" start="0.015"/>
    </ScalarVariable>
    <!-- 55 -->
    <ScalarVariable name="platform.joint_angle[1]" valueReference="54" description="Angle of spherical joint 1 in the platform frame" causality="parameter" variability="fixed">
      <Real unit="rad" displayUnit="deg" start="0.5235987755982988"/>
    </ScalarVariable>
    <!-- 56 -->
    <ScalarVariable name="platform.joint_angle[2]" valueReference="55" description="Angle of spherical joint 2 in the platform frame" causality="parameter" variability="fixed">
      <Real unit="rad" displayUnit="deg" start="2.443460952792061"/>
    </ScalarVariable>
    <!-- 57 -->
    <ScalarVariable name="platform.joint_angle[3]" valueReference="56" description="Angle of spherical joint 3 in the platform frame" causality="parameter" variability="fixed">
      <Real unit="rad" displayUnit="deg" start="4.886921905584122"/>
    </ScalarVariable>
    <!-- 58 -->
    <ScalarVariable name="mass.carriage" valueReference="57" description="Mass of each circular actuator carriage" causality="parameter" variability="fixed">
      <Real unit="kg" start="0.328"/>
    </ScalarVariable>
    <!-- 59 -->
    <ScalarVariable name="mass.slider" valueReference="58" description="Mass of each vertical actuator joint/housing (slider)" causality="parameter" variability="fixed">
      <Real unit="kg" start="0.545"/>
    </ScalarVariable>
    <!-- 60 -->
    <ScalarVariable name="mass.column" valueReference="59" description="Mass of each column" causality="parameter" variability="fixed">
      <Real unit="kg" start="0.976"/>
    </ScalarVariable>
    <!-- 61 -->
    <ScalarVariable name="mass.platform" valueReference="60" description="Mass of platform + spindle" causality="parameter" variability="fixed">
      <Real unit="kg" start="0.158"/>
    </ScalarVariable>
    <!-- 62 -->
    <ScalarVariable name="q0.theta[1]" valueReference="61" description="Initial and servo reference angle of circular actuator 1" causality="parameter" variability="fixed">
      <Real unit="rad" displayUnit="deg" start="0.5235987755982988"/>
    </ScalarVariable>
    <!-- 63 -->
    <ScalarVariable name="q0.theta[2]" valueReference="62" description="Initial and servo reference angle of circular actuator 2" causality="parameter" variability="fixed">
      <Real unit="rad" displayUnit="deg" start="2.443460952792061"/>
    </ScalarVariable>
    <!-- 64 -->
    <ScalarVariable name="q0.theta[3]" valueReference="63" description="Initial and servo reference angle of circular actuator 3" causality="parameter" variability="fixed">
      <Real unit="rad" displayUnit="deg" start="4.886921905584122"/>
    </ScalarVariable>
    <!-- 65 -->
    <ScalarVariable name="q0.d[1]" valueReference="64" description="Initial and servo reference height of vertical actuator 1" causality="parameter" variability="fixed">
      <Real unit="m" start="0.164"/>
    </ScalarVariable>
    <!-- 66 -->
    <ScalarVariable name="q0.d[2]" valueReference="65" description="Initial and servo reference height of vertical actuator 2" causality="parameter" variability="fixed">
      <Real unit="m" start="0.163"/>
    </ScalarVariable>
    <!-- 67 -->
    <ScalarVariable name="q0.d[3]" valueReference="66" description="Initial and servo reference height of vertical actuator 3" causality="parameter" variability="fixed">
      <Real unit="m" start="0.163"/>
    </ScalarVariable>
    <!-- 68 -->
    <ScalarVariable name="modes" valueReference="67" description="Shape functions per direction per link (1..6)" causality="parameter" variability="fixed">
      <Integer min="1" max="6" start="2"/>
    </ScalarVariable>
    <!-- 69 -->
    <ScalarVariable name="shape.out_of_plane" valueReference="68" description="Family of the out-of-plane shapes: 1 = recommended (Table 2 for the mass ratio), 2 = fixed_free, 3 = fixed_pinned, 4 = fixed_fixed, 5 = fixed_mass" causality="parameter" variability="fixed">
      <Integer start="1" min="1" max="5"/>
    </ScalarVariable>
    <!-- 70 -->
    <ScalarVariable name="shape.in_plane" valueReference="69" description="Family of the in-plane shapes: 1 = recommended (Table 2), 2 = pinned_free, 3 = pinned_pinned, 4 = pinned_fixed, 5 = pinned_mass" causality="parameter" variability="fixed">
      <Integer start="1" min="1" max="5"/>
    </ScalarVariable>
    <!-- 71 -->
    <ScalarVariable name="shape.out_of_plane_set" valueReference="70" description="Explicit out-of-plane shape set such as fixed-mass:1,fixed-pinned:1; overrides shape.out_of_plane when not empty" causality="parameter" variability="fixed">
      <String start=""/>
    </ScalarVariable>
    <!-- 72 -->
    <ScalarVariable name="shape.in_plane_set" valueReference="71" description="Explicit in-plane shape set such as pinned-pinned:1,pinned-pinned:2; overrides shape.in_plane when not empty" causality="parameter" variability="fixed">
      <String start=""/>
    </ScalarVariable>
    <!-- 73 -->
    <ScalarVariable name="shape.tip_inertia" valueReference="72" description="Tip rotary inertia J of the shape functions: 1 = zero (spherical joint, default), 2 = platform (I_xx/3 of the platform), 3 = explicit (shape.J_in, shape.J_out)" causality="parameter" variability="fixed">
      <Integer start="1" min="1" max="3"/>
    </ScalarVariable>
    <!-- 74 -->
    <ScalarVariable name="shape.J_in" valueReference="73" description="In-plane tip inertia J, used when shape.tip_inertia = explicit" causality="parameter" variability="fixed">
      <Real unit="kg.m2" start="0.0"/>
    </ScalarVariable>
    <!-- 75 -->
    <ScalarVariable name="shape.J_out" valueReference="74" description="Out-of-plane tip inertia J, used when shape.tip_inertia = explicit" causality="parameter" variability="fixed">
      <Real unit="kg.m2" start="0.0"/>
    </ScalarVariable>
    <!-- 76 -->
    <ScalarVariable name="damping.zeta" valueReference="75" description="Modal damping ratio of the link modes (0 to &lt; 1)" causality="parameter" variability="fixed">
      <Real unit="1" start="0.0"/>
    </ScalarVariable>
    <!-- 77 -->
    <ScalarVariable name="gravity" valueReference="76" description="Gravitational acceleration (along -z)" causality="parameter" variability="fixed">
      <Real unit="m/s2" start="9.81"/>
    </ScalarVariable>
    <!-- 78 -->
    <ScalarVariable name="servo.enabled" valueReference="77" description="Built-in joint servo holding q0: tau = Kp (q0 - q_a) - Kd dq_a/dt + tau_g" causality="parameter" variability="fixed">
      <Boolean start="true"/>
    </ScalarVariable>
    <!-- 79 -->
    <ScalarVariable name="servo.Kp_theta" valueReference="78" description="Servo stiffness of the circular actuators" causality="parameter" variability="fixed">
      <Real unit="N.m/rad" start="2000.0"/>
    </ScalarVariable>
    <!-- 80 -->
    <ScalarVariable name="servo.Kd_theta" valueReference="79" description="Servo damping of the circular actuators" causality="parameter" variability="fixed">
      <Real unit="N.m.s/rad" start="13.0"/>
    </ScalarVariable>
    <!-- 81 -->
    <ScalarVariable name="servo.Kp_d" valueReference="80" description="Servo stiffness of the vertical actuators" causality="parameter" variability="fixed">
      <Real unit="N/m" start="40000.0"/>
    </ScalarVariable>
    <!-- 82 -->
    <ScalarVariable name="servo.Kd_d" valueReference="81" description="Servo damping of the vertical actuators" causality="parameter" variability="fixed">
      <Real unit="N.s/m" start="240.0"/>
    </ScalarVariable>
    <!-- 83 -->
    <ScalarVariable name="init.static_equilibrium" valueReference="82" description="Start the links at their static deflection under gravity (else undeformed, q_f0 = 0)" causality="parameter" variability="fixed">
      <Boolean start="true"/>
    </ScalarVariable>
    <!-- 84 -->
    <ScalarVariable name="solver.rtol" valueReference="83" description="Relative tolerance of the internal Radau IIA integrator (replaced by the experiment tolerance when one is given)" causality="parameter" variability="fixed">
      <Real unit="1" start="1e-06"/>
    </ScalarVariable>
    <!-- 85 -->
    <ScalarVariable name="solver.atol" valueReference="84" description="Absolute tolerance on every integration variable (q_a - q0, q_f, u_a, u_f)" causality="parameter" variability="fixed">
      <Real unit="1" start="1e-10"/>
    </ScalarVariable>
    <!-- 86 -->
    <ScalarVariable name="solver.max_step" valueReference="85" description="Largest internal integrator step" causality="parameter" variability="fixed">
      <Real unit="s" start="0.001"/>
    </ScalarVariable>
    <!-- 87 -->
    <ScalarVariable name="solver.method" valueReference="86" description="Internal integration method: 1 = radau (general stiff integrator), 2 = linearized (exact propagator of the linearised dynamics, refreshed as the configuration moves; a residual indicator warns when the motion leaves its range), 3 = auto (linearized while its validity indicator and refresh rate say it is accurate and cheap, radau otherwise; the default)" causality="parameter" variability="fixed">
      <Integer start="3" min="1" max="3"/>
    </ScalarVariable>
    <!-- 88 -->
    <ScalarVariable name="mass_ratio" valueReference="87" description="Mass ratio r = mass.platform / (3 m_link)" causality="calculatedParameter" variability="fixed">
      <Real unit="1"/>
    </ScalarVariable>
    <!-- 89 -->
    <ScalarVariable name="link.f_in[1]" valueReference="88" description="Single-link natural frequency 1, in-plane shape set with the tip load (0 beyond modes)" causality="calculatedParameter" variability="fixed">
      <Real unit="Hz"/>
    </ScalarVariable>
    <!-- 90 -->
    <ScalarVariable name="link.f_in[2]" valueReference="89" description="Single-link natural frequency 2, in-plane shape set with the tip load (0 beyond modes)" causality="calculatedParameter" variability="fixed">
      <Real unit="Hz"/>
    </ScalarVariable>
    <!-- 91 -->
    <ScalarVariable name="link.f_in[3]" valueReference="90" description="Single-link natural frequency 3, in-plane shape set with the tip load (0 beyond modes)" causality="calculatedParameter" variability="fixed">
      <Real unit="Hz"/>
    </ScalarVariable>
    <!-- 92 -->
    <ScalarVariable name="link.f_in[4]" valueReference="91" description="Single-link natural frequency 4, in-plane shape set with the tip load (0 beyond modes)" causality="calculatedParameter" variability="fixed">
      <Real unit="Hz"/>
    </ScalarVariable>
    <!-- 93 -->
    <ScalarVariable name="link.f_in[5]" valueReference="92" description="Single-link natural frequency 5, in-plane shape set with the tip load (0 beyond modes)" causality="calculatedParameter" variability="fixed">
      <Real unit="Hz"/>
    </ScalarVariable>
    <!-- 94 -->
    <ScalarVariable name="link.f_in[6]" valueReference="93" description="Single-link natural frequency 6, in-plane shape set with the tip load (0 beyond modes)" causality="calculatedParameter" variability="fixed">
      <Real unit="Hz"/>
    </ScalarVariable>
    <!-- 95 -->
    <ScalarVariable name="link.f_out[1]" valueReference="94" description="Single-link natural frequency 1, out-of-plane shape set with the tip load (0 beyond modes)" causality="calculatedParameter" variability="fixed">
      <Real unit="Hz"/>
    </ScalarVariable>
    <!-- 96 -->
    <ScalarVariable name="link.f_out[2]" valueReference="95" description="Single-link natural frequency 2, out-of-plane shape set with the tip load (0 beyond modes)" causality="calculatedParameter" variability="fixed">
      <Real unit="Hz"/>
    </ScalarVariable>
    <!-- 97 -->
    <ScalarVariable name="link.f_out[3]" valueReference="96" description="Single-link natural frequency 3, out-of-plane shape set with the tip load (0 beyond modes)" causality="calculatedParameter" variability="fixed">
      <Real unit="Hz"/>
    </ScalarVariable>
    <!-- 98 -->
    <ScalarVariable name="link.f_out[4]" valueReference="97" description="Single-link natural frequency 4, out-of-plane shape set with the tip load (0 beyond modes)" causality="calculatedParameter" variability="fixed">
      <Real unit="Hz"/>
    </ScalarVariable>
    <!-- 99 -->
    <ScalarVariable name="link.f_out[5]" valueReference="98" description="Single-link natural frequency 5, out-of-plane shape set with the tip load (0 beyond modes)" causality="calculatedParameter" variability="fixed">
      <Real unit="Hz"/>
    </ScalarVariable>
    <!-- 100 -->
    <ScalarVariable name="link.f_out[6]" valueReference="99" description="Single-link natural frequency 6, out-of-plane shape set with the tip load (0 beyond modes)" causality="calculatedParameter" variability="fixed">
      <Real unit="Hz"/>
    </ScalarVariable>
    <!-- 101 -->
    <ScalarVariable name="solver.refresh_distance" valueReference="100" description="linearized method: re-linearise when a coordinate (m, rad) has moved this far from the linearisation point; the error scales with it" causality="parameter" variability="fixed">
      <Real unit="m" start="1e-05" min="1e-09"/>
    </ScalarVariable>
    <!-- 102 -->
    <ScalarVariable name="tool.deviation[1]" valueReference="101" description="Tooltip position minus the commanded tooltip position tool.r_command (the initial tooltip while no motion is commanded): servo compliance, tracking error and link elasticity together, without the commanded motion itself; what a cutting-force model regenerates on (MILLING.md), x" causality="output" variability="continuous">
      <Real unit="m"/>
    </ScalarVariable>
    <!-- 103 -->
    <ScalarVariable name="tool.deviation[2]" valueReference="102" description="Tooltip position minus the commanded tooltip position tool.r_command (the initial tooltip while no motion is commanded): servo compliance, tracking error and link elasticity together, without the commanded motion itself; what a cutting-force model regenerates on (MILLING.md), y" causality="output" variability="continuous">
      <Real unit="m"/>
    </ScalarVariable>
    <!-- 104 -->
    <ScalarVariable name="tool.deviation[3]" valueReference="103" description="Tooltip position minus the commanded tooltip position tool.r_command (the initial tooltip while no motion is commanded): servo compliance, tracking error and link elasticity together, without the commanded motion itself; what a cutting-force model regenerates on (MILLING.md), z" causality="output" variability="continuous">
      <Real unit="m"/>
    </ScalarVariable>
    <!-- 105 -->
    <ScalarVariable name="tool.r_cmd[1]" valueReference="104" description="Commanded tool position as an offset from its initial position, frame O, x (0 = no motion): the built-in servo tracks the joint setpoints of the rigid inverse kinematics with the platform at its initial orientation; input derivatives give the velocity feed-forward; a setpoint outside the workspace is an error of fmi2DoStep" causality="input" variability="continuous">
      <Real unit="m" start="0.0" min="-1.0" max="1.0"/>
    </ScalarVariable>
    <!-- 106 -->
    <ScalarVariable name="tool.r_cmd[2]" valueReference="105" description="Commanded tool position as an offset from its initial position, frame O, y (0 = no motion): the built-in servo tracks the joint setpoints of the rigid inverse kinematics with the platform at its initial orientation; input derivatives give the velocity feed-forward; a setpoint outside the workspace is an error of fmi2DoStep" causality="input" variability="continuous">
      <Real unit="m" start="0.0" min="-1.0" max="1.0"/>
    </ScalarVariable>
    <!-- 107 -->
    <ScalarVariable name="tool.r_cmd[3]" valueReference="106" description="Commanded tool position as an offset from its initial position, frame O, z (0 = no motion): the built-in servo tracks the joint setpoints of the rigid inverse kinematics with the platform at its initial orientation; input derivatives give the velocity feed-forward; a setpoint outside the workspace is an error of fmi2DoStep" causality="input" variability="continuous">
      <Real unit="m" start="0.0" min="-1.0" max="1.0"/>
    </ScalarVariable>
    <!-- 108 -->
    <ScalarVariable name="q_cmd.theta[1]" valueReference="107" description="Setpoint of circular actuator 1 as an offset from q0.theta[1], added to the setpoint of tool.r_cmd (0 = no motion); input derivatives give the velocity feed-forward" causality="input" variability="continuous">
      <Real unit="rad" displayUnit="deg" start="0.0" min="-6.283185307179586" max="6.283185307179586"/>
    </ScalarVariable>
    <!-- 109 -->
    <ScalarVariable name="q_cmd.theta[2]" valueReference="108" description="Setpoint of circular actuator 2 as an offset from q0.theta[2], added to the setpoint of tool.r_cmd (0 = no motion); input derivatives give the velocity feed-forward" causality="input" variability="continuous">
      <Real unit="rad" displayUnit="deg" start="0.0" min="-6.283185307179586" max="6.283185307179586"/>
    </ScalarVariable>
    <!-- 110 -->
    <ScalarVariable name="q_cmd.theta[3]" valueReference="109" description="Setpoint of circular actuator 3 as an offset from q0.theta[3], added to the setpoint of tool.r_cmd (0 = no motion); input derivatives give the velocity feed-forward" causality="input" variability="continuous">
      <Real unit="rad" displayUnit="deg" start="0.0" min="-6.283185307179586" max="6.283185307179586"/>
    </ScalarVariable>
    <!-- 111 -->
    <ScalarVariable name="q_cmd.d[1]" valueReference="110" description="Setpoint of vertical actuator 1 as an offset from q0.d[1], added to the setpoint of tool.r_cmd (0 = no motion); input derivatives give the velocity feed-forward" causality="input" variability="continuous">
      <Real unit="m" start="0.0" min="-1.0" max="1.0"/>
    </ScalarVariable>
    <!-- 112 -->
    <ScalarVariable name="q_cmd.d[2]" valueReference="111" description="Setpoint of vertical actuator 2 as an offset from q0.d[2], added to the setpoint of tool.r_cmd (0 = no motion); input derivatives give the velocity feed-forward" causality="input" variability="continuous">
      <Real unit="m" start="0.0" min="-1.0" max="1.0"/>
    </ScalarVariable>
    <!-- 113 -->
    <ScalarVariable name="q_cmd.d[3]" valueReference="112" description="Setpoint of vertical actuator 3 as an offset from q0.d[3], added to the setpoint of tool.r_cmd (0 = no motion); input derivatives give the velocity feed-forward" causality="input" variability="continuous">
      <Real unit="m" start="0.0" min="-1.0" max="1.0"/>
    </ScalarVariable>
    <!-- 114 -->
    <ScalarVariable name="servo.gravity_grid" valueReference="113" description="Anchor spacing (m or rad, per actuated coordinate) of the servo's gravity compensation tau_g(q_ref): exact static solve at the grid points, linear extrapolation with its gradient in between" causality="parameter" variability="fixed">
      <Real unit="m" start="0.001" min="1e-06"/>
    </ScalarVariable>
    <!-- 115 -->
    <ScalarVariable name="tool.r_command[1]" valueReference="114" description="Commanded tooltip position in frame O, x: the rigid tooltip of the commanded pose plus the tooltip's static deflection offset at t = 0 (the initial tooltip while no motion is commanded); tool.deviation = tool.r - tool.r_command" causality="output" variability="continuous">
      <Real unit="m"/>
    </ScalarVariable>
    <!-- 116 -->
    <ScalarVariable name="tool.r_command[2]" valueReference="115" description="Commanded tooltip position in frame O, y: the rigid tooltip of the commanded pose plus the tooltip's static deflection offset at t = 0 (the initial tooltip while no motion is commanded); tool.deviation = tool.r - tool.r_command" causality="output" variability="continuous">
      <Real unit="m"/>
    </ScalarVariable>
    <!-- 117 -->
    <ScalarVariable name="tool.r_command[3]" valueReference="116" description="Commanded tooltip position in frame O, z: the rigid tooltip of the commanded pose plus the tooltip's static deflection offset at t = 0 (the initial tooltip while no motion is commanded); tool.deviation = tool.r - tool.r_command" causality="output" variability="continuous">
      <Real unit="m"/>
    </ScalarVariable>
    <!-- 118 -->
    <ScalarVariable name="slider.d_max" valueReference="117" description="Top of the slider travel: a commanded pose with a slider height d_i above it (or below 0, the base) leaves the workspace and is refused (fmi2Discard); Table 1 gives no column height" causality="parameter" variability="fixed">
      <Real unit="m" start="0.3" min="0.0" max="10.0"/>
    </ScalarVariable>
    <!-- 119 -->
    <ScalarVariable name="solver.max_steps_per_call" valueReference="118" description="Budget of one fmi2DoStep: the largest number of internal step attempts of radau; a step over it is discarded (fmi2Discard, the state stays at the start of the step)" causality="parameter" variability="fixed">
      <Integer start="100000" min="1" max="1000000000"/>
    </ScalarVariable>
    <!-- 120 -->
    <ScalarVariable name="solver.max_wall_time" valueReference="119" description="Budget of one fmi2DoStep: wall-clock limit (s) of the internal integration; a step over it is discarded (fmi2Discard, the state stays at the start of the step)" causality="parameter" variability="fixed">
      <Real unit="s" start="10.0" min="0.001"/>
    </ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="10" dependencies=""/>
      <Unknown index="11" dependencies=""/>
      <Unknown index="12" dependencies=""/>
      <Unknown index="13" dependencies=""/>
      <Unknown index="14" dependencies=""/>
      <Unknown index="15" dependencies=""/>
      <Unknown index="16" dependencies=""/>
      <Unknown index="17" dependencies=""/>
      <Unknown index="18" dependencies=""/>
      <Unknown index="19" dependencies="1 2 3 4 5 6 7 8 9 105 106 107 108 109 110 111 112 113" dependenciesKind="dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent"/>
      <Unknown index="20" dependencies="1 2 3 4 5 6 7 8 9 105 106 107 108 109 110 111 112 113" dependenciesKind="dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent"/>
      <Unknown index="21" dependencies="1 2 3 4 5 6 7 8 9 105 106 107 108 109 110 111 112 113" dependenciesKind="dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent"/>
      <Unknown index="22" dependencies=""/>
      <Unknown index="23" dependencies=""/>
      <Unknown index="24" dependencies=""/>
      <Unknown index="25" dependencies=""/>
      <Unknown index="26" dependencies=""/>
      <Unknown index="27" dependencies=""/>
      <Unknown index="28" dependencies=""/>
      <Unknown index="29" dependencies=""/>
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
      <Unknown index="102" dependencies="105 106 107 108 109 110 111 112 113" dependenciesKind="dependent dependent dependent dependent dependent dependent dependent dependent dependent"/>
      <Unknown index="103" dependencies="105 106 107 108 109 110 111 112 113" dependenciesKind="dependent dependent dependent dependent dependent dependent dependent dependent dependent"/>
      <Unknown index="104" dependencies="105 106 107 108 109 110 111 112 113" dependenciesKind="dependent dependent dependent dependent dependent dependent dependent dependent dependent"/>
      <Unknown index="115" dependencies="105 106 107 108 109 110 111 112 113" dependenciesKind="dependent dependent dependent dependent dependent dependent dependent dependent dependent"/>
      <Unknown index="116" dependencies="105 106 107 108 109 110 111 112 113" dependenciesKind="dependent dependent dependent dependent dependent dependent dependent dependent dependent"/>
      <Unknown index="117" dependencies="105 106 107 108 109 110 111 112 113" dependenciesKind="dependent dependent dependent dependent dependent dependent dependent dependent dependent"/>
    </Outputs>
    <InitialUnknowns>
      <Unknown index="10"/>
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
      <Unknown index="22"/>
      <Unknown index="23"/>
      <Unknown index="24"/>
      <Unknown index="25"/>
      <Unknown index="26"/>
      <Unknown index="27"/>
      <Unknown index="28"/>
      <Unknown index="29"/>
      <Unknown index="30"/>
      <Unknown index="31"/>
      <Unknown index="32"/>
      <Unknown index="33"/>
      <Unknown index="34"/>
      <Unknown index="35"/>
      <Unknown index="36"/>
      <Unknown index="37"/>
      <Unknown index="38"/>
      <Unknown index="39"/>
      <Unknown index="40"/>
      <Unknown index="41"/>
      <Unknown index="42"/>
      <Unknown index="43"/>
      <Unknown index="44"/>
      <Unknown index="45"/>
      <Unknown index="88"/>
      <Unknown index="89"/>
      <Unknown index="90"/>
      <Unknown index="91"/>
      <Unknown index="92"/>
      <Unknown index="93"/>
      <Unknown index="94"/>
      <Unknown index="95"/>
      <Unknown index="96"/>
      <Unknown index="97"/>
      <Unknown index="98"/>
      <Unknown index="99"/>
      <Unknown index="100"/>
      <Unknown index="102"/>
      <Unknown index="103"/>
      <Unknown index="104"/>
      <Unknown index="115"/>
      <Unknown index="116"/>
      <Unknown index="117"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>

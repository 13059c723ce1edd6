<?xml version="1.0" encoding="UTF-8"?>
<!-- The interface of MillingForce.fmu: the single source of truth. build.rs turns it into the Rust variable table; keep MILLING.md names. -->
<fmiModelDescription
  fmiVersion="2.0"
  modelName="MillingForce"
  guid="{3c9a7e21-0d4b-4f6a-b8e5-91d2c6a04f37}"
  description="Mechanistic cutting-force model of end milling with helix slices and regenerative chip thickness (MILLING.md; Altintas, Manufacturing Automation, Ch. 2-3)"
  author="PKM-Flex"
  version="0.1.0"
  license="MIT"
  generationTool="PKM-Flex 0.1.0 (Rust)"
  generationDateAndTime="2026-12-15T12:00:00Z"
  variableNamingConvention="structured">
  <CoSimulation
    modelIdentifier="MillingForce"
    needsExecutionTool="false"
    canHandleVariableCommunicationStepSize="true"
    canInterpolateInputs="true"
    maxOutputDerivativeOrder="1"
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
    <Unit name="N">
      <BaseUnit kg="1" m="1" s="-2"/>
    </Unit>
    <Unit name="W">
      <BaseUnit kg="1" m="2" s="-3"/>
    </Unit>
    <Unit name="rad">
      <BaseUnit rad="1"/>
      <DisplayUnit name="deg" factor="57.29577951308232"/>
    </Unit>
    <Unit name="rpm">
      <BaseUnit s="-1" rad="1" factor="0.10471975511965977"/>
    </Unit>
    <Unit name="N/m2">
      <BaseUnit kg="1" m="-1" s="-2"/>
    </Unit>
    <Unit name="N/m">
      <BaseUnit kg="1" s="-2"/>
    </Unit>
    <Unit name="1"/>
  </UnitDefinitions>
  <LogCategories>
    <Category name="logEvents" description="Lifecycle: instantiation, initialization, termination, reset"/>
    <Category name="logStatusWarning" description="Warnings"/>
    <Category name="logStatusError" description="Errors: illegal call sequences, invalid values"/>
    <Category name="logAll" description="Every call"/>
  </LogCategories>
  <DefaultExperiment startTime="0.0" stopTime="0.05" stepSize="1e-05" tolerance="1e-06"/>
  <ModelVariables>
    <!-- 1 -->
    <ScalarVariable name="dr[1]" valueReference="0" description="Tool displacement relative to the workpiece in frame O, x: connect PkmFlex tool.deviation[1] (the total tooltip deviation); x and y enter the chip thickness" causality="input" variability="continuous">
      <Real unit="m" start="0.0" min="-1.0" max="1.0"/>
    </ScalarVariable>
    <!-- 2 -->
    <ScalarVariable name="dr[2]" valueReference="1" description="Tool displacement relative to the workpiece in frame O, y: connect PkmFlex tool.deviation[2] (the total tooltip deviation); x and y enter the chip thickness" causality="input" variability="continuous">
      <Real unit="m" start="0.0" min="-1.0" max="1.0"/>
    </ScalarVariable>
    <!-- 3 -->
    <ScalarVariable name="dr[3]" valueReference="2" description="Tool displacement relative to the workpiece in frame O, z: connect PkmFlex tool.deviation[3] (the total tooltip deviation); x and y enter the chip thickness" causality="input" variability="continuous">
      <Real unit="m" start="0.0" min="-1.0" max="1.0"/>
    </ScalarVariable>
    <!-- 4 -->
    <ScalarVariable name="a_p" valueReference="3" description="Axial depth of cut (0: out of the cut); a master may ramp it in and out" causality="input" variability="continuous">
      <Real unit="m" start="0.0" min="0.0" max="0.1"/>
    </ScalarVariable>
    <!-- 5 -->
    <ScalarVariable name="n" valueReference="4" description="Spindle speed; the spindle angle is its integral, and the previous tooth passage is found from the angle history" causality="input" variability="continuous">
      <Real unit="rpm" start="30000.0" min="0.0" max="1000000.0"/>
    </ScalarVariable>
    <!-- 6 -->
    <ScalarVariable name="f_z" valueReference="5" description="Feed per tooth" causality="input" variability="continuous">
      <Real unit="m" start="5e-06" min="0.0" max="0.01"/>
    </ScalarVariable>
    <!-- 7 -->
    <ScalarVariable name="F_tool[1]" valueReference="6" description="Cutting force on the tool in frame O, x: connect to PkmFlex F_tool[1]" causality="output" variability="continuous">
      <Real unit="N"/>
    </ScalarVariable>
    <!-- 8 -->
    <ScalarVariable name="F_tool[2]" valueReference="7" description="Cutting force on the tool in frame O, y: connect to PkmFlex F_tool[2]" causality="output" variability="continuous">
      <Real unit="N"/>
    </ScalarVariable>
    <!-- 9 -->
    <ScalarVariable name="F_tool[3]" valueReference="8" description="Cutting force on the tool in frame O, z: connect to PkmFlex F_tool[3]; along +z toward the spindle" causality="output" variability="continuous">
      <Real unit="N"/>
    </ScalarVariable>
    <!-- 10 -->
    <ScalarVariable name="power" valueReference="9" description="Cutting power: the tangential force of every cutting edge element times its cutting speed" causality="output" variability="continuous">
      <Real unit="W"/>
    </ScalarVariable>
    <!-- 11 -->
    <ScalarVariable name="h_max" valueReference="10" description="Largest chip thickness over the cutting edge elements now" causality="output" variability="continuous">
      <Real unit="m"/>
    </ScalarVariable>
    <!-- 12 -->
    <ScalarVariable name="teeth_in_cut" valueReference="11" description="Number of teeth that have at least one slice in the cut now" causality="output" variability="continuous">
      <Real unit="1"/>
    </ScalarVariable>
    <!-- 13 -->
    <ScalarVariable name="teeth" valueReference="12" description="Number of teeth N" causality="parameter" variability="fixed">
      <Integer start="2" min="1" max="16"/>
    </ScalarVariable>
    <!-- 14 -->
    <ScalarVariable name="D" valueReference="13" description="Tool diameter" causality="parameter" variability="fixed">
      <Real unit="m" start="0.002" min="1e-06" max="1.0"/>
    </ScalarVariable>
    <!-- 15 -->
    <ScalarVariable name="helix" valueReference="14" description="Helix angle beta (0: straight flutes)" causality="parameter" variability="fixed">
      <Real unit="rad" displayUnit="deg" start="0.5235987755982988" min="-1.5" max="1.5"/>
    </ScalarVariable>
    <!-- 16 -->
    <ScalarVariable name="pitch" valueReference="15" description="Pitch angles between consecutive teeth in deg, comma-separated (N values summing to 360); empty: uniform pitch" causality="parameter" variability="fixed">
      <String start=""/>
    </ScalarVariable>
    <!-- 17 -->
    <ScalarVariable name="immersion" valueReference="16" description="Radial immersion a_e/D in (0, 1]; 1 is slotting" causality="parameter" variability="fixed">
      <Real unit="1" start="1.0" min="0.0" max="1.0"/>
    </ScalarVariable>
    <!-- 18 -->
    <ScalarVariable name="up_milling" valueReference="17" description="true: up-milling (the cut starts at phi = 0); false: down-milling (it ends at phi = pi)" causality="parameter" variability="fixed">
      <Boolean start="false"/>
    </ScalarVariable>
    <!-- 19 -->
    <ScalarVariable name="feed_angle" valueReference="18" description="Feed direction psi: angle of the feed x_F from x of frame O, in the xy plane" causality="parameter" variability="fixed">
      <Real unit="rad" displayUnit="deg" start="0.0" min="-6.283185307179586" max="6.283185307179586"/>
    </ScalarVariable>
    <!-- 20 -->
    <ScalarVariable name="K_tc" valueReference="19" description="Tangential cutting coefficient (default Al7075-T6, MILLING.md)" causality="parameter" variability="fixed">
      <Real unit="N/m2" start="767010000.0" min="-1e13" max="1e13"/>
    </ScalarVariable>
    <!-- 21 -->
    <ScalarVariable name="K_te" valueReference="20" description="Tangential edge coefficient (default Al7075-T6, MILLING.md)" causality="parameter" variability="fixed">
      <Real unit="N/m" start="27700.0" min="-1e13" max="1e13"/>
    </ScalarVariable>
    <!-- 22 -->
    <ScalarVariable name="K_rc" valueReference="21" description="Radial cutting coefficient (default Al7075-T6, MILLING.md)" causality="parameter" variability="fixed">
      <Real unit="N/m2" start="168800000.0" min="-1e13" max="1e13"/>
    </ScalarVariable>
    <!-- 23 -->
    <ScalarVariable name="K_re" valueReference="22" description="Radial edge coefficient (default Al7075-T6, MILLING.md)" causality="parameter" variability="fixed">
      <Real unit="N/m" start="26600.0" min="-1e13" max="1e13"/>
    </ScalarVariable>
    <!-- 24 -->
    <ScalarVariable name="K_ac" valueReference="23" description="Axial cutting coefficient (default Al7075-T6, MILLING.md)" causality="parameter" variability="fixed">
      <Real unit="N/m2" start="222000000.0" min="-1e13" max="1e13"/>
    </ScalarVariable>
    <!-- 25 -->
    <ScalarVariable name="K_ae" valueReference="24" description="Axial edge coefficient (default Al7075-T6, MILLING.md)" causality="parameter" variability="fixed">
      <Real unit="N/m" start="700.0" min="-1e13" max="1e13"/>
    </ScalarVariable>
    <!-- 26 -->
    <ScalarVariable name="slices" valueReference="25" description="Number of axial slices (disc elements) of the cut; 0: automatic, from the helix lag" causality="parameter" variability="fixed">
      <Integer start="0" min="0" max="1000"/>
    </ScalarVariable>
    <!-- 27 -->
    <ScalarVariable name="runout.offset" valueReference="26" description="Radial runout: offset of the tool axis from the spindle axis" causality="parameter" variability="fixed">
      <Real unit="m" start="0.0" min="0.0" max="0.01"/>
    </ScalarVariable>
    <!-- 28 -->
    <ScalarVariable name="runout.angle" valueReference="27" description="Radial runout: angle of the offset, from tooth 1" causality="parameter" variability="fixed">
      <Real unit="rad" displayUnit="deg" start="0.0" min="-6.283185307179586" max="6.283185307179586"/>
    </ScalarVariable>
    <!-- 29 -->
    <ScalarVariable name="feed_direction" valueReference="28" description="Feed direction of a toolpath: turns the feed frame x_F by this angle from feed_angle (total psi = feed_angle + feed_direction), held over a step; a master sets it to the direction of the path tangent" causality="input" variability="continuous">
      <Real unit="rad" displayUnit="deg" start="0.0" min="-6.283185307179586" max="6.283185307179586"/>
    </ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="7" dependencies="1 2 4 6 29" dependenciesKind="dependent dependent dependent dependent dependent"/>
      <Unknown index="8" dependencies="1 2 4 6 29" dependenciesKind="dependent dependent dependent dependent dependent"/>
      <Unknown index="9" dependencies="1 2 4 6 29" dependenciesKind="dependent dependent dependent dependent dependent"/>
      <Unknown index="10" dependencies="1 2 4 5 6 29" dependenciesKind="dependent dependent dependent dependent dependent dependent"/>
      <Unknown index="11" dependencies="1 2 4 6 29" dependenciesKind="dependent dependent dependent dependent dependent"/>
      <Unknown index="12" dependencies="1 2 4 6 29" dependenciesKind="dependent dependent dependent dependent dependent"/>
    </Outputs>
    <InitialUnknowns>
      <Unknown index="7"/>
      <Unknown index="8"/>
      <Unknown index="9"/>
      <Unknown index="10"/>
      <Unknown index="11"/>
      <Unknown index="12"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>

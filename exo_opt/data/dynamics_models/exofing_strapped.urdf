<?xml version="1.0"?>
<!--
  ExoFing with the finger strapped to the device (ExoFing seed sec. 3.2, multibody model):
  the same eight-bar and finger as exofing.urdf (all lengths and reconstructed values from
  there), but the finger is not a rigid part of the loops. Two device bodies are added:

  * rocker_ea2: the rocker E-A2 of four-bar 1 as a device link turning about its ground pivot
    A2 (eq. (1): A2-A1 is a fixed vector), placed at the nominal MCP centre. Four-bar 1
    (D0-D-E-A2) then closes inside the device (loop e_loop, cut at E). The proximal phalanx
    is strapped to it at two points A2' and A3 on the phalanx axis, 11 mm and 32 mm from the
    MCP (a quarter and three quarters of the 43 mm phalanx): loops strap_a2, strap_a3
    (planar point couplings, 2 rows each).
  * thimble: the slider of the guide at C (prismatic joint "slide" along the guide, 57 deg to
    A-C as in exofing.urdf); the distal phalanx is strapped in it at A4: loop strap_a4
    (planar fixed coupling: 2 translation rows and the rotation row).

  The strap loops are spring-dampers (exo_opt.dynamics.constrained: CompliantClosure), not
  closures: declared rigid they would over-constrain the finger (11 rows for 8 DOF), which is why
  this file is kept apart from urdf/ (where every model closes). Use urdf/exofing.urdf for the
  kinematics with a rigid attachment. Inertias are placeholders here: the dynamics sets
  them from the geometry (exo_opt.dynamics.exofing).
-->
<robot name="exofing_strapped">
  <link name="hand">
    <inertial><origin xyz="0 0 0"/><mass value="0.25"/><inertia ixx="1e-4" iyy="1e-4" izz="1e-4" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <!-- finger phalanges; x along each phalanx -->
  <link name="proximal">
    <inertial><origin xyz="0.0215 0 0"/><mass value="0.01"/><inertia ixx="1e-8" iyy="1.542e-06" izz="1.542e-06" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0.0215 0 0" rpy="0 1.5707963 0"/><geometry><cylinder radius="0.008" length="0.0430"/></geometry></visual>
  </link>
  <link name="middle">
    <inertial><origin xyz="0.0140 0 0"/><mass value="0.005"/><inertia ixx="1e-8" iyy="3.277e-07" izz="3.277e-07" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0.0140 0 0" rpy="0 1.5707963 0"/><geometry><cylinder radius="0.007" length="0.0280"/></geometry></visual>
  </link>
  <link name="distal">
    <inertial><origin xyz="0.0125 0 0"/><mass value="0.004"/><inertia ixx="1e-8" iyy="2.093e-07" izz="2.093e-07" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0.0125 0 0" rpy="0 1.5707963 0"/><geometry><cylinder radius="0.006" length="0.0250"/></geometry></visual>
  </link>
  <link name="fingertip"/>
  <link name="crank_d0d">
    <inertial><origin xyz="0.0160 0 0"/><mass value="0.004"/><inertia ixx="1e-8" iyy="3.423e-07" izz="3.423e-07" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0.0160 0 0" rpy="0 1.5707963 0"/><geometry><cylinder radius="0.002" length="0.0320"/></geometry></visual>
  </link>
  <!-- coupler D-E: carries motor 2 (B0) and the pin A0 = E -->
  <link name="coupler_de">
    <inertial><origin xyz="0.0290 0 0"/><mass value="0.01"/><inertia ixx="1e-8" iyy="2.814e-06" izz="2.814e-06" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0.0290 0 0" rpy="0 1.5707963 0"/><geometry><cylinder radius="0.002" length="0.0581"/></geometry></visual>
  </link>
  <link name="crank_b0b">
    <inertial><origin xyz="0.0230 0 0"/><mass value="0.005"/><inertia ixx="1e-8" iyy="8.827e-07" izz="8.827e-07" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0.0230 0 0" rpy="0 1.5707963 0"/><geometry><cylinder radius="0.002" length="0.0460"/></geometry></visual>
  </link>
  <link name="rocker_a0a">
    <inertial><origin xyz="0.0241 0 0"/><mass value="0.005"/><inertia ixx="1e-8" iyy="9.690e-07" izz="9.690e-07" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0.0241 0 0" rpy="0 1.5707963 0"/><geometry><cylinder radius="0.002" length="0.0482"/></geometry></visual>
  </link>
  <!-- rigid triangle B-A-C; x from A toward B -->
  <link name="coupler_bac">
    <inertial><origin xyz="0.0124 0 0"/><mass value="0.006"/><inertia ixx="1e-8" iyy="3.110e-07" izz="3.110e-07" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0.0124 0 0" rpy="0 1.5707963 0"/><geometry><cylinder radius="0.002" length="0.0249"/></geometry></visual>
  </link>
  <link name="point_c"/>
  <!-- device rocker E-A2 (pivot A2 at the nominal MCP centre) and the distal thimble -->
  <link name="rocker_ea2">
    <inertial><origin xyz="0.012 -0.0147 0"/><mass value="0.001"/><inertia ixx="1e-8" iyy="1e-8" izz="1e-7" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <link name="thimble">
    <inertial><origin xyz="0.0 0 0"/><mass value="0.001"/><inertia ixx="1e-8" iyy="1e-8" izz="1e-8" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>

  <!-- ============================ finger ============================ -->
  <!-- MCP = A2 (rocker pivot of four-bar 1) -->
  <joint name="mcp" type="revolute">
    <parent link="hand"/><child link="proximal"/>
    <origin xyz="0.0586 0.0206 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-0.35" upper="1.75" effort="2" velocity="10"/>
  </joint>
  <joint name="pip" type="revolute">
    <parent link="proximal"/><child link="middle"/>
    <origin xyz="0.043 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-0.1" upper="1.9" effort="2" velocity="10"/>
  </joint>
  <!-- PIP-DIP 28 mm (Table I prints 428.0 mm: typo) -->
  <joint name="dip" type="revolute">
    <parent link="middle"/><child link="distal"/>
    <origin xyz="0.028 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-0.2" upper="1.6" effort="1" velocity="10"/>
  </joint>
  <joint name="tip" type="fixed">
    <parent link="distal"/><child link="fingertip"/>
    <origin xyz="0.025 0 0" rpy="0 0 0"/>
  </joint>

  <!-- ========================= four-bar 1 ========================= -->
  <joint name="rocker" type="revolute">
    <parent link="hand"/><child link="rocker_ea2"/>
    <origin xyz="0.0586 0.0206 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-0.35" upper="1.75" effort="2" velocity="10"/>
  </joint>
  <!-- motor 1 at D0 = A2 + (-A2A1, -A1D0); coordinate = delta, the crank angle from x -->
  <joint name="delta" type="revolute">
    <parent link="hand"/><child link="crank_d0d"/>
    <origin xyz="0.0146 -0.0072 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="0.55" upper="1.10" effort="1.5" velocity="6"/>
  </joint>
  <joint name="d_joint" type="revolute">
    <parent link="crank_d0d"/><child link="coupler_de"/>
    <origin xyz="0.032 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3.1416" upper="3.1416" effort="1" velocity="10"/>
  </joint>
  <!-- closure at E: E is 58.1 mm along D-E and E-A2 = 38.016 mm from A2 on the rocker -->
  <loop_joint name="e_loop" type="revolute">
    <link1 link="coupler_de" xyz="0.0581 0 0" rpy="0 0 0"/>
    <link2 link="rocker_ea2" xyz="0.024134 -0.029373 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
  </loop_joint>

  <!-- ========================= four-bar 2 ========================= -->
  <joint name="a0_joint" type="revolute">
    <parent link="coupler_de"/><child link="rocker_a0a"/>
    <origin xyz="0.0581 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3.1416" upper="3.1416" effort="1" velocity="10"/>
  </joint>
  <!-- motor 2 at B0 on D-E (A0-B0 = 19.5 mm); axis -z with zero offset so the coordinate is beta -->
  <joint name="beta" type="revolute">
    <parent link="coupler_de"/><child link="crank_b0b"/>
    <origin xyz="0.05261 0.01871 0" rpy="0 0 3.446"/><axis xyz="0 0 -1"/>
    <limit lower="-0.20" upper="0.60" effort="1.5" velocity="6"/>
  </joint>
  <joint name="a_joint" type="revolute">
    <parent link="rocker_a0a"/><child link="coupler_bac"/>
    <origin xyz="0.0482 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3.1416" upper="3.1416" effort="1" velocity="10"/>
  </joint>
  <joint name="c_point" type="fixed">
    <parent link="coupler_bac"/><child link="point_c"/>
    <origin xyz="-0.02503 0.01778 0" rpy="0 0 3.51890"/>
  </joint>
  <!-- closure at B: B0-B = 46.0 on the crank, A-B = 24.9 on the coupler -->
  <loop_joint name="b_loop" type="revolute">
    <link1 link="crank_b0b" xyz="0.046 0 0" rpy="0 0 0"/>
    <link2 link="coupler_bac" xyz="0.0249 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
  </loop_joint>
  <!-- guide at C: the thimble slides along it (the former prismatic closure c_prism) -->
  <joint name="slide" type="prismatic">
    <parent link="coupler_bac"/><child link="thimble"/>
    <origin xyz="-0.02503 0.01778 0" rpy="0 0 3.51890"/><axis xyz="1 0 0"/>
    <limit lower="-0.02" upper="0.06" effort="10" velocity="1"/>
  </joint>
  <!-- straps: proximal phalanx on the rocker at 11 and 32 mm, distal phalanx in the thimble at A4 -->
  <loop_joint name="strap_a2" type="revolute">
    <link1 link="rocker_ea2" xyz="0.011 0 0" rpy="0 0 0"/>
    <link2 link="proximal" xyz="0.011 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
  </loop_joint>
  <loop_joint name="strap_a3" type="revolute">
    <link1 link="rocker_ea2" xyz="0.032 0 0" rpy="0 0 0"/>
    <link2 link="proximal" xyz="0.032 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
  </loop_joint>
  <loop_joint name="strap_a4" type="fixed">
    <link1 link="thimble" xyz="0 0 0" rpy="0 0 0"/>
    <link2 link="distal" xyz="0 0.0088 0" rpy="0 0 0"/>
  </loop_joint>

  <exo_opt plane="0 0 1">
    <actuated joints="delta beta"/>
    <sensed joints="delta beta"/>
    <limb joints="mcp pip dip"/>
    <configuration name="nominal"
       values="delta:0.942478 d_joint:-1.372122 rocker:0.125799 mcp:0.125799 pip:0.301225 dip:0.201098 beta:0.338594 a0_joint:2.29984 a_joint:1.522212 slide:0.0258336"/>
    <!-- Table I lengths as placement parameters (bounds: printable, plausible 3D-print range) -->
    <parameter name="l_D0D" nominal="0.032" lower="0.015" upper="0.060" std="0.0005" unit="m" side="exo" note="crank D0-D (Table I)">
      <target joint="d_joint" axis="x"/>
    </parameter>
    <parameter name="l_DE" nominal="0.0581" lower="0.030" upper="0.080" std="0.0005" unit="m" side="exo" note="coupler D-E (Table I); moves E = A0 and B0 with it">
      <target loop="e_loop" frame="link1" axis="x"/>
      <target joint="a0_joint" axis="x"/>
      <target joint="beta" axis="x"/>
    </parameter>
    <parameter name="l_EA2" nominal="0.0380163" lower="0.020" upper="0.060" std="0.001" unit="m" side="exo" note="rocker E-A2 (reconstructed)">
      <target loop="e_loop" frame="link2" axis="x" scale="0.634836"/>
      <target loop="e_loop" frame="link2" axis="y" scale="-0.772647"/>
    </parameter>
    <parameter name="l_B0B" nominal="0.046" lower="0.020" upper="0.070" std="0.0005" unit="m" side="exo" note="crank B0-B (Table I)">
      <target loop="b_loop" frame="link1" axis="x"/>
    </parameter>
    <parameter name="l_A0A" nominal="0.0482" lower="0.020" upper="0.070" std="0.0005" unit="m" side="exo" note="rocker A0-A (Table I)">
      <target joint="a_joint" axis="x"/>
    </parameter>
    <parameter name="l_AB" nominal="0.0249" lower="0.012" upper="0.045" std="0.0005" unit="m" side="exo" note="coupler side A-B (Table I)">
      <target loop="b_loop" frame="link2" axis="x"/>
    </parameter>
    <parameter name="l_prox" nominal="0.043" lower="0.030" upper="0.056" std="0.003" unit="m" side="finger" note="MCP-PIP (Table I)">
      <target joint="pip" axis="x"/>
    </parameter>
    <parameter name="l_mid" nominal="0.028" lower="0.019" upper="0.037" std="0.003" unit="m" side="finger" note="PIP-DIP (Table I, 28 not 428)">
      <target joint="dip" axis="x"/>
    </parameter>
  </exo_opt>
</robot>

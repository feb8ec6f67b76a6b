<!--
  LEAP Hand, right (16 DoF), hand-written MJCF for t2r_toolkit.

  Kinematics, limits, masses and collision boxes come from the public dex-urdf
  leap_hand_right.urdf (LEAP Hand, MIT licence, Copyright 2023 Ananye Agarwal).
  Every body pos/quat is the origin xyz/rpy of the URDF joint named in the comment
  (rpy converted to a wxyz quaternion, R = Rz(yaw) Ry(pitch) Rx(roll)); joint axes are
  in the child frame, as in URDF.
  Box sizes are half of the URDF full edge lengths.

  Not from the URDF (our approximations):
   - inertias: diaginertia of a solid box with the link mass, spanning the bounding
     box of the link's collision geoms (centred on it); URDF masses kept;
   - fingertip pads *_tip_pad: capsules (radius 8 mm, 16 mm wide) replacing the
     unavailable rounded tip meshes (white_tip*.obj).  In every distal frame the
     palmar (pad) side is -x (flexion turns -x towards the palm), -y is distal, the
     tip head lies on the lateral centreline.  The capsule axis runs along -y, 2 mm
     to the palmar side (its palmar surface flush with the bracket plate at x=-0.010),
     from just past the bracket to a cap whose distal end is at the tip head;
   - palm_pad_1..4: thin boxes (2.5 mm) on the palmar face of the palm boxes
     (z = -0.0345 in palm_lower), 2.25 mm proud of it, cut in four quadrants at
     x = -0.060 (edge between palm boxes 6 and 7, wrist/finger side) and at the
     middle-finger centreline y = -0.0378 (thumb/little side).  On the wrist side
     the palm boxes stop at y = -0.027 (the thumb base mechanism sits beyond), so
     palm_pad_3 ends there too (clear of the thumb links at rest);
   - joint damping/armature, contact defaults.
  Joint names "0".."15" are the Dynamixel ids.  Sim angle 0 = flat open hand
  (real motor angle minus pi).  No actuators / sensors: the toolkit adds them.

  palm_lower frame (FK at qpos = 0): +x wrist -> fingers, +y towards the thumb
  (index side), -z = palmar normal (fingers flex towards -z).
-->
<mujoco model="leap_right">
  <compiler angle="radian" autolimits="true"/>
  <option integrator="implicitfast"/>

  <default>
    <joint type="hinge" damping="0.1" armature="0.001"/>
    <geom condim="3" friction="1 0.005 0.0001"/>  <!-- MuJoCo default solref/solimp -->
    <site group="3" size="0.002" rgba="1 0 0 1"/>
    <default class="collision">
      <geom type="box" rgba="0.2 0.2 0.2 1"/>
    </default>
    <default class="tip_pad">
      <geom type="capsule" rgba="0.95 0.95 0.95 1"/>
    </default>
    <default class="palm_pad">
      <geom type="box" rgba="0.1 0.6 0.9 1"/>
    </default>
  </default>

  <worldbody>
    <!-- URDF root link "base" (no geoms) at the world origin -->
    <body name="base">

      <!-- URDF joint "base_joint" (fixed): base -> palm_lower, xyz 0 0.038 0.098, rpy 0 -1.57079 0 -->
      <body name="palm_lower" pos="0 0.038 0.098" quat="0.707109018042797 0 -0.707104544323222 0">
        <inertial pos="-0.049 -0.0355208 -0.011304" mass="0.237" diaginertia="0.000332262 0.000248382 0.000494838"/>
        <!-- collision boxes of URDF link palm_lower -->
        <geom name="palm_lower_0" class="collision" size="0.011 0.013 0.017" pos="-0.009 0.008 -0.011"/>
        <geom name="palm_lower_1" class="collision" size="0.011 0.013 0.017" pos="-0.009 -0.037 -0.011"/>
        <geom name="palm_lower_2" class="collision" size="0.011 0.013 0.017" pos="-0.009 -0.082 -0.011"/>
        <geom name="palm_lower_3" class="collision" size="0.029 0.01 0.023" pos="-0.066 -0.078 -0.0115" quat="0.989016304778417 0 0 -0.147806457512674"/>  <!-- rpy 0 0 -0.2967 -->
        <geom name="palm_lower_4" class="collision" size="0.01 0.06 0.015" pos="-0.03 -0.035 -0.003"/>
        <geom name="palm_lower_5" class="collision" size="0.005 0.06 0.01" pos="-0.032 -0.035 -0.024" quat="0.923955699470272 0 0.38249949727601 0"/>  <!-- rpy 0 0.785 0 -->
        <geom name="palm_lower_6" class="collision" size="0.012 0.058 0.023" pos="-0.048 -0.033 -0.0115"/>
        <geom name="palm_lower_7" class="collision" size="0.022 0.026 0.023" pos="-0.078 -0.053 -0.0115"/>
        <geom name="palm_lower_8" class="collision" size="0.002 0.018 0.017" pos="-0.098 -0.009 -0.006"/>
        <geom name="palm_lower_9" class="collision" size="0.022 0.028 0.002" pos="-0.078 -0.003 0.01"/>
        <!-- palm tactile pads (not in the URDF): palmar face z = -0.0345, pads 2.5 mm thick,
             face x from -0.099 (wrist) to -0.034 (fingers), y from -0.094 (ring side) to 0.024 (thumb side);
             x split at -0.06 (finger side x > split), y split at -0.0378 (thumb side y > split) -->
        <geom name="palm_pad_1" class="palm_pad" size="0.013 0.0309 0.00125" pos="-0.047 -0.0069 -0.0355"/>  <!-- finger-side, thumb-side -->
        <geom name="palm_pad_2" class="palm_pad" size="0.013 0.0281 0.00125" pos="-0.047 -0.0659 -0.0355"/>  <!-- finger-side, little(ring)-side -->
        <geom name="palm_pad_3" class="palm_pad" size="0.0195 0.0054 0.00125" pos="-0.0795 -0.0324 -0.0355"/>  <!-- wrist-side, thumb-side -->
        <geom name="palm_pad_4" class="palm_pad" size="0.0195 0.0281 0.00125" pos="-0.0795 -0.0659 -0.0355"/>  <!-- wrist-side, little(ring)-side -->

        <!-- URDF joint "1" (revolute): palm_lower -> mcp_joint, xyz -0.007 0.023 -0.0187, rpy 1.57079 1.57079 0 -->
        <body name="mcp_joint" pos="-0.007 0.023 -0.0187" quat="0.500003163397448 0.499999999989993 0.499999999989993 -0.499996836602552">
          <inertial pos="-0.0166 0.0285 0.015" mass="0.044" diaginertia="2.12117e-05 1.51295e-05 2.68372e-05"/>
          <joint name="1" axis="0 0 -1" range="-0.314 2.23" actuatorfrcrange="-0.95 0.95"/>
          <!-- collision boxes of URDF link mcp_joint -->
          <geom name="mcp_joint_0" class="collision" size="0.01 0.003 0.017" pos="0 0.018 0.0147"/>
          <geom name="mcp_joint_1" class="collision" size="0.014 0.02 0.01" pos="-0.027 0.042 0.015"/>
          <geom name="mcp_joint_2" class="collision" size="0.017 0.003 0.01" pos="-0.0262 0.02 0.0146"/>
          <geom name="mcp_joint_3" class="collision" size="0.01 0.012 0.004" pos="-0.0295 0.035 0.029"/>
          <geom name="mcp_joint_4" class="collision" size="0.007 0.01 0.002" pos="0 0.005 0.03"/>
          <geom name="mcp_joint_5" class="collision" size="0.007 0.01 0.002" pos="0 0.005 -0.001"/>

          <!-- URDF joint "0" (revolute): mcp_joint -> pip, xyz -0.0122 0.0381 0.0145, rpy -1.57079 0 1.57079 -->
          <body name="pip" pos="-0.0122 0.0381 0.0145" quat="0.500003163397448 -0.499999999989993 -0.499996836602552 0.499999999989993">
            <inertial pos="0.0075 -0.0002 -0.011" mass="0.032" diaginertia="3.09333e-06 4.37333e-06 4.88533e-06"/>
            <joint name="0" axis="0 0 -1" range="-1.047 1.047" actuatorfrcrange="-0.95 0.95"/>
            <!-- collision boxes of URDF link pip -->
            <geom name="pip_0" class="collision" size="0.017 0.013 0.011" pos="0.0075 -0.0002 -0.011"/>

            <!-- URDF joint "2" (revolute): pip -> dip, xyz 0.015 0.0143 -0.013, rpy 1.57079 -1.57079 0 -->
            <body name="dip" pos="0.015 0.0143 -0.013" quat="0.500003163397448 0.499999999989993 -0.499999999989993 0.499996836602552">
              <inertial pos="0.00725 -0.02025 0.015" mass="0.037" diaginertia="1.17421e-05 7.23427e-06 1.18477e-05"/>
              <joint name="2" axis="0 0 -1" range="-0.506 1.885" actuatorfrcrange="-0.95 0.95"/>
              <!-- collision boxes of URDF link dip -->
              <geom name="dip_0" class="collision" size="0.008 0.003 0.013" pos="0 -0.02 0.015"/>
              <geom name="dip_1" class="collision" size="0.01 0.002 0.017" pos="0 -0.016 0.015"/>
              <geom name="dip_2" class="collision" size="0.007 0.01 0.002" pos="0 -0.0045 0.03"/>
              <geom name="dip_3" class="collision" size="0.007 0.01 0.002" pos="0 -0.0045 0"/>
              <geom name="dip_4" class="collision" size="0.017 0.011 0.013" pos="0.0075 -0.035 0.015"/>

              <!-- URDF joint "3" (revolute): dip -> fingertip, xyz 0 -0.0361 0.0002, rpy 0 0 0 -->
              <body name="fingertip" pos="0 -0.0361 0.0002">
                <inertial pos="0 -0.0215 0.0145" mass="0.016" diaginertia="5.37867e-06 2.16667e-06 4.27867e-06"/>
                <joint name="3" axis="0 0 -1" range="-0.366 2.042" actuatorfrcrange="-0.95 0.95"/>
                <!-- collision boxes of URDF link fingertip -->
                <geom name="fingertip_0" class="collision" size="0.01 0.003 0.015" pos="0 -0.017 0.015"/>
                <geom name="fingertip_1" class="collision" size="0.007 0.011 0.002" pos="0 -0.006 0.03"/>
                <geom name="fingertip_2" class="collision" size="0.007 0.011 0.002" pos="0 -0.006 -0.001"/>
                <!-- rounded tip pad replacing URDF collision mesh meshes/collision/white_tip.obj (entry 3);
                     capsule on -x (palmar side), cap ending at the tip head -->
                <geom name="index_tip_pad" class="tip_pad" size="0.008" fromto="-0.002 -0.025 0.015 -0.002 -0.04 0.015"/>
                <!-- URDF fixed joint index_tip: fingertip -> index_tip_head -->
                <site name="index_tip_head" pos="0 -0.048 0.015"/>
              </body>
            </body>
          </body>
        </body>

        <!-- URDF joint "5" (revolute): palm_lower -> mcp_joint_2, xyz -0.0071 -0.0224 -0.0187, rpy 1.57079 1.57079 0 -->
        <body name="mcp_joint_2" pos="-0.0071 -0.0224 -0.0187" quat="0.500003163397448 0.499999999989993 0.499999999989993 -0.499996836602552">
          <inertial pos="-0.0166 0.0285 0.015" mass="0.044" diaginertia="2.12117e-05 1.51295e-05 2.68372e-05"/>
          <joint name="5" axis="0 0 -1" range="-0.314 2.23" actuatorfrcrange="-0.95 0.95"/>
          <!-- collision boxes of URDF link mcp_joint_2 -->
          <geom name="mcp_joint_2_0" class="collision" size="0.01 0.003 0.017" pos="0 0.018 0.0147"/>
          <geom name="mcp_joint_2_1" class="collision" size="0.014 0.02 0.01" pos="-0.027 0.042 0.015"/>
          <geom name="mcp_joint_2_2" class="collision" size="0.017 0.003 0.01" pos="-0.0262 0.02 0.0146"/>
          <geom name="mcp_joint_2_3" class="collision" size="0.01 0.012 0.004" pos="-0.0295 0.035 0.029"/>
          <geom name="mcp_joint_2_4" class="collision" size="0.007 0.01 0.002" pos="0 0.005 0.03"/>
          <geom name="mcp_joint_2_5" class="collision" size="0.007 0.01 0.002" pos="0 0.005 -0.001"/>

          <!-- URDF joint "4" (revolute): mcp_joint_2 -> pip_2, xyz -0.0122 0.0381 0.0145, rpy -1.57079 0 1.57079 -->
          <body name="pip_2" pos="-0.0122 0.0381 0.0145" quat="0.500003163397448 -0.499999999989993 -0.499996836602552 0.499999999989993">
            <inertial pos="0.0075 -0.0002 -0.011" mass="0.032" diaginertia="3.09333e-06 4.37333e-06 4.88533e-06"/>
            <joint name="4" axis="0 0 -1" range="-1.047 1.047" actuatorfrcrange="-0.95 0.95"/>
            <!-- collision boxes of URDF link pip_2 -->
            <geom name="pip_2_0" class="collision" size="0.017 0.013 0.011" pos="0.0075 -0.0002 -0.011"/>

            <!-- URDF joint "6" (revolute): pip_2 -> dip_2, xyz 0.015 0.0143 -0.013, rpy 1.57079 -1.57079 0 -->
            <body name="dip_2" pos="0.015 0.0143 -0.013" quat="0.500003163397448 0.499999999989993 -0.499999999989993 0.499996836602552">
              <inertial pos="0.00725 -0.02025 0.015" mass="0.037" diaginertia="1.17421e-05 7.23427e-06 1.18477e-05"/>
              <joint name="6" axis="0 0 -1" range="-0.506 1.885" actuatorfrcrange="-0.95 0.95"/>
              <!-- collision boxes of URDF link dip_2 -->
              <geom name="dip_2_0" class="collision" size="0.008 0.003 0.013" pos="0 -0.02 0.015"/>
              <geom name="dip_2_1" class="collision" size="0.01 0.002 0.017" pos="0 -0.016 0.015"/>
              <geom name="dip_2_2" class="collision" size="0.007 0.01 0.002" pos="0 -0.0045 0.03"/>
              <geom name="dip_2_3" class="collision" size="0.007 0.01 0.002" pos="0 -0.0045 0"/>
              <geom name="dip_2_4" class="collision" size="0.017 0.011 0.013" pos="0.0075 -0.035 0.015"/>

              <!-- URDF joint "7" (revolute): dip_2 -> fingertip_2, xyz 0 -0.0361 0.0002, rpy 0 0 0 -->
              <body name="fingertip_2" pos="0 -0.0361 0.0002">
                <inertial pos="0 -0.0215 0.0145" mass="0.016" diaginertia="5.37867e-06 2.16667e-06 4.27867e-06"/>
                <joint name="7" axis="0 0 -1" range="-0.366 2.042" actuatorfrcrange="-0.95 0.95"/>
                <!-- collision boxes of URDF link fingertip_2 -->
                <geom name="fingertip_2_0" class="collision" size="0.01 0.003 0.015" pos="0 -0.017 0.015"/>
                <geom name="fingertip_2_1" class="collision" size="0.007 0.011 0.002" pos="0 -0.006 0.03"/>
                <geom name="fingertip_2_2" class="collision" size="0.007 0.011 0.002" pos="0 -0.006 -0.001"/>
                <!-- rounded tip pad replacing URDF collision mesh meshes/collision/white_tip.obj (entry 3);
                     capsule on -x (palmar side), cap ending at the tip head -->
                <geom name="middle_tip_pad" class="tip_pad" size="0.008" fromto="-0.002 -0.025 0.015 -0.002 -0.04 0.015"/>
                <!-- URDF fixed joint middle_tip: fingertip_2 -> middle_tip_head -->
                <site name="middle_tip_head" pos="0 -0.048 0.015"/>
              </body>
            </body>
          </body>
        </body>

        <!-- URDF joint "9" (revolute): palm_lower -> mcp_joint_3, xyz -0.00709 -0.0678 -0.0187, rpy 1.57079 1.57079 0 -->
        <body name="mcp_joint_3" pos="-0.00709 -0.0678 -0.0187" quat="0.500003163397448 0.499999999989993 0.499999999989993 -0.499996836602552">
          <inertial pos="-0.0166 0.0285 0.015" mass="0.044" diaginertia="2.12117e-05 1.51295e-05 2.68372e-05"/>
          <joint name="9" axis="0 0 -1" range="-0.314 2.23" actuatorfrcrange="-0.95 0.95"/>
          <!-- collision boxes of URDF link mcp_joint_3 -->
          <geom name="mcp_joint_3_0" class="collision" size="0.01 0.003 0.017" pos="0 0.018 0.0147"/>
          <geom name="mcp_joint_3_1" class="collision" size="0.014 0.02 0.01" pos="-0.027 0.042 0.015"/>
          <geom name="mcp_joint_3_2" class="collision" size="0.017 0.003 0.01" pos="-0.0262 0.02 0.0146"/>
          <geom name="mcp_joint_3_3" class="collision" size="0.01 0.012 0.004" pos="-0.0295 0.035 0.029"/>
          <geom name="mcp_joint_3_4" class="collision" size="0.007 0.01 0.002" pos="0 0.005 0.03"/>
          <geom name="mcp_joint_3_5" class="collision" size="0.007 0.01 0.002" pos="0 0.005 -0.001"/>

          <!-- URDF joint "8" (revolute): mcp_joint_3 -> pip_3, xyz -0.0122 0.0381 0.0145, rpy -1.57079 0 1.57079 -->
          <body name="pip_3" pos="-0.0122 0.0381 0.0145" quat="0.500003163397448 -0.499999999989993 -0.499996836602552 0.499999999989993">
            <inertial pos="0.0075 -0.0002 -0.011" mass="0.032" diaginertia="3.09333e-06 4.37333e-06 4.88533e-06"/>
            <joint name="8" axis="0 0 -1" range="-1.047 1.047" actuatorfrcrange="-0.95 0.95"/>
            <!-- collision boxes of URDF link pip_3 -->
            <geom name="pip_3_0" class="collision" size="0.017 0.013 0.011" pos="0.0075 -0.0002 -0.011"/>

            <!-- URDF joint "10" (revolute): pip_3 -> dip_3, xyz 0.015 0.0143 -0.013, rpy 1.57079 -1.57079 0 -->
            <body name="dip_3" pos="0.015 0.0143 -0.013" quat="0.500003163397448 0.499999999989993 -0.499999999989993 0.499996836602552">
              <inertial pos="0.00725 -0.02025 0.015" mass="0.037" diaginertia="1.17421e-05 7.23427e-06 1.18477e-05"/>
              <joint name="10" axis="0 0 -1" range="-0.506 1.885" actuatorfrcrange="-0.95 0.95"/>
              <!-- collision boxes of URDF link dip_3 -->
              <geom name="dip_3_0" class="collision" size="0.008 0.003 0.013" pos="0 -0.02 0.015"/>
              <geom name="dip_3_1" class="collision" size="0.01 0.002 0.017" pos="0 -0.016 0.015"/>
              <geom name="dip_3_2" class="collision" size="0.007 0.01 0.002" pos="0 -0.0045 0.03"/>
              <geom name="dip_3_3" class="collision" size="0.007 0.01 0.002" pos="0 -0.0045 0"/>
              <geom name="dip_3_4" class="collision" size="0.017 0.011 0.013" pos="0.0075 -0.035 0.015"/>

              <!-- URDF joint "11" (revolute): dip_3 -> fingertip_3, xyz 0 -0.03609 0.0002, rpy 0 0 0 -->
              <body name="fingertip_3" pos="0 -0.03609 0.0002">
                <inertial pos="0 -0.0215 0.0145" mass="0.016" diaginertia="5.37867e-06 2.16667e-06 4.27867e-06"/>
                <joint name="11" axis="0 0 -1" range="-0.366 2.042" actuatorfrcrange="-0.95 0.95"/>
                <!-- collision boxes of URDF link fingertip_3 -->
                <geom name="fingertip_3_0" class="collision" size="0.01 0.003 0.015" pos="0 -0.017 0.015"/>
                <geom name="fingertip_3_1" class="collision" size="0.007 0.011 0.002" pos="0 -0.006 0.03"/>
                <geom name="fingertip_3_2" class="collision" size="0.007 0.011 0.002" pos="0 -0.006 -0.001"/>
                <!-- rounded tip pad replacing URDF collision mesh meshes/collision/white_tip.obj (entry 3);
                     capsule on -x (palmar side), cap ending at the tip head -->
                <geom name="ring_tip_pad" class="tip_pad" size="0.008" fromto="-0.002 -0.025 0.015 -0.002 -0.04 0.015"/>
                <!-- URDF fixed joint ring_tip: fingertip_3 -> ring_tip_head -->
                <site name="ring_tip_head" pos="0 -0.048 0.015"/>
              </body>
            </body>
          </body>
        </body>

        <!-- URDF joint "12" (revolute): palm_lower -> thumb_temp_base, xyz -0.0693 -0.0012 -0.0216, rpy 0 1.57079 0 -->
        <body name="thumb_temp_base" pos="-0.0693 -0.0012 -0.0216" quat="0.707109018042797 0 0.707104544323222 0">
          <inertial pos="0.0075 -0.0002 -0.011" mass="0.032" diaginertia="3.09333e-06 4.37333e-06 4.88533e-06"/>
          <joint name="12" axis="0 0 -1" range="-0.349 2.094" actuatorfrcrange="-0.95 0.95"/>
          <!-- collision boxes of URDF link thumb_temp_base -->
          <geom name="thumb_temp_base_0" class="collision" size="0.017 0.013 0.011" pos="0.0075 -0.0002 -0.011"/>

          <!-- URDF joint "13" (revolute): thumb_temp_base -> thumb_pip, xyz 0 0.0143 -0.013, rpy 1.57079 -1.57079 0 -->
          <body name="thumb_pip" pos="0 0.0143 -0.013" quat="0.500003163397448 0.499999999989993 -0.499999999989993 0.499996836602552">
            <inertial pos="0 0 -0.01125" mass="0.003" diaginertia="4.27063e-07 2.19062e-07 3.7e-07"/>
            <joint name="13" axis="0 0 -1" range="-0.47 2.443" actuatorfrcrange="-0.95 0.95"/>
            <!-- collision boxes of URDF link thumb_pip -->
            <geom name="thumb_pip_0" class="collision" size="0.009 0.0165 0.002" pos="0 0 -0.0015"/>
            <geom name="thumb_pip_1" class="collision" size="0.007 0.002 0.01" pos="0 -0.015 -0.013"/>
            <geom name="thumb_pip_2" class="collision" size="0.007 0.002 0.01" pos="0 0.015 -0.013"/>

            <!-- URDF joint "14" (revolute): thumb_pip -> thumb_dip, xyz 0 0.0145 -0.017, rpy -1.57079 0 0 -->
            <body name="thumb_dip" pos="0 0.0145 -0.017" quat="0.707109018042797 -0.707104544323222 0 0">
              <inertial pos="-0.00425 0.02125 -0.014" mass="0.038" diaginertia="1.56378e-05 6.23279e-06 1.45493e-05"/>
              <joint name="14" axis="0 0 -1" range="-1.2 1.9" actuatorfrcrange="-0.95 0.95"/>
              <!-- collision boxes of URDF link thumb_dip -->
              <geom name="thumb_dip_0" class="collision" size="0.01 0.02 0.012" pos="0 0.0105 -0.014"/>
              <geom name="thumb_dip_1" class="collision" size="0.01 0.002 0.016" pos="0 0.031 -0.015"/>
              <geom name="thumb_dip_2" class="collision" size="0.007 0.01 0.002" pos="0 0.042 0.001"/>
              <geom name="thumb_dip_3" class="collision" size="0.007 0.01 0.002" pos="0 0.042 -0.029"/>
              <geom name="thumb_dip_4" class="collision" size="0.005 0.012 0.009" pos="-0.0135 0.0175 -0.011656"/>

              <!-- URDF joint "15" (revolute): thumb_dip -> thumb_fingertip, xyz 0 0.0466 0.0002, rpy 0 0 3.14159 -->
              <body name="thumb_fingertip" pos="0 0.0466 0.0002" quat="1.32679489667753e-06 0 0 0.99999999999912">
                <inertial pos="0.0045 -0.02525 -0.014" mass="0.049" diaginertia="2.33985e-05 7.10908e-06 2.31576e-05"/>
                <joint name="15" axis="0 0 -1" range="-1.34 1.88" actuatorfrcrange="-0.95 0.95"/>
                <!-- collision boxes of URDF link thumb_fingertip -->
                <geom name="thumb_fingertip_0" class="collision" size="0.01 0.018 0.012" pos="0 -0.0085 -0.015"/>
                <geom name="thumb_fingertip_1" class="collision" size="0.01 0.002 0.015" pos="0 -0.029 -0.014"/>
                <geom name="thumb_fingertip_2" class="collision" size="0.004 0.012 0.009" pos="0.015 -0.0175 -0.0115"/>
                <!-- rounded tip pad replacing URDF collision mesh meshes/collision/white_tip_thumb.obj (entry 3);
                     capsule on -x (pad side, facing the fingers (+x of palm_lower) at qpos=0), cap ending at the tip head -->
                <geom name="thumb_tip_pad" class="tip_pad" size="0.008" fromto="-0.002 -0.039 -0.015 -0.002 -0.052 -0.015"/>
                <!-- URDF fixed joint thumb_tip: thumb_fingertip -> thumb_tip_head -->
                <site name="thumb_tip_head" pos="0 -0.06 -0.015"/>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <contact>
    <!-- palm_lower is welded to the world, so MuJoCo's parent-child filter does not
         apply to it: exclude its four child links explicitly.  The MCP brackets
         (mcp_joint*_4) touch the palm MCP motor boxes (palm_lower_0..2) at qpos=0, and
         the thumb base motor box (thumb_temp_base_0) swings through palm_lower_7 as
         joint 12 turns (its motor is mounted in the palm). -->
    <exclude body1="palm_lower" body2="mcp_joint"/>
    <exclude body1="palm_lower" body2="mcp_joint_2"/>
    <exclude body1="palm_lower" body2="mcp_joint_3"/>
    <exclude body1="palm_lower" body2="thumb_temp_base"/>
  </contact>
</mujoco>

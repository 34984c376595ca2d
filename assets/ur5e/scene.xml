<!--
  pibb-tl base scene: the UR5e standing on a table.

  World frame = task frame, in metres: the table top is the plane z = 0 and the
  robot's mounting plate sits on it at the origin, so a task's x-y (and z)
  coordinates are world coordinates. The task area is in front of the robot,
  x = 0.1 .. 0.8, y = -0.5 .. 0.5; camera `task_cam` looks at it from the
  front, above, at about 43 deg below the horizon, with the robot at the far
  edge of the image (image right = world +y, image down = towards +x).

  Visual quality settings are MuJoCo's defaults (4x MSAA, 4096 shadow map):
  pibb_tl.envs.rendering's "pretty" preset uses them as they are, the "fast"
  (headless CPU) preset turns them down when it creates a renderer.
  Task geometry (regions, obstacles, the human workspace) is added by
  pibb_tl.envs.scene.build_spec with MjSpec.
-->
<mujoco model="ur5e_table_scene">
  <include file="ur5e.xml"/>

  <statistic center="0.4 0 0.2" extent="1.2"/>

  <visual>
    <!-- offscreen buffer large enough for 1280x960 renders -->
    <global azimuth="180" elevation="-35" offwidth="1280" offheight="960"/>
    <headlight diffuse="0.5 0.5 0.5" ambient="0.25 0.25 0.25" specular="0 0 0"/>
    <rgba haze="0.15 0.25 0.35 1"/>
  </visual>

  <asset>
    <texture type="skybox" builtin="gradient" rgb1="0.3 0.5 0.7" rgb2="0 0 0" width="512" height="3072"/>
    <texture type="2d" name="groundplane" builtin="checker" mark="edge" rgb1="0.2 0.3 0.4"
      rgb2="0.1 0.2 0.3" markrgb="0.8 0.8 0.8" width="300" height="300"/>
    <material name="groundplane" texture="groundplane" texuniform="true" texrepeat="5 5" reflectance="0.2"/>
    <material name="tabletop" rgba="0.72 0.62 0.5 1" specular="0.1" shininess="0.1"/>
    <material name="tableleg" rgba="0.35 0.35 0.38 1"/>
  </asset>

  <worldbody>
    <light name="key" pos="0.4 -0.6 2.5" dir="0 0.24 -1" directional="true" diffuse="0.6 0.6 0.6"/>
    <light name="fill" pos="1.5 0.8 1.5" dir="-0.7 -0.4 -0.6" diffuse="0.25 0.25 0.25" castshadow="false"/>

    <!-- floor 0.75 m below the table top -->
    <geom name="floor" type="plane" size="0 0 0.05" pos="0 0 -0.75" material="groundplane"/>

    <!-- table: 1.4 m (x, from -0.35 to 1.05) by 1.5 m (y), 4 cm thick, top at z = 0 -->
    <body name="table" pos="0.35 0 0">
      <geom name="table_top" type="box" size="0.7 0.75 0.02" pos="0 0 -0.02" material="tabletop"/>
      <geom name="table_leg_1" type="box" size="0.03 0.03 0.355" pos="0.64 0.69 -0.395" material="tableleg"/>
      <geom name="table_leg_2" type="box" size="0.03 0.03 0.355" pos="0.64 -0.69 -0.395" material="tableleg"/>
      <geom name="table_leg_3" type="box" size="0.03 0.03 0.355" pos="-0.64 0.69 -0.395" material="tableleg"/>
      <geom name="table_leg_4" type="box" size="0.03 0.03 0.355" pos="-0.64 -0.69 -0.395" material="tableleg"/>
    </body>

    <!-- front view of the task area: at (1.75, 0, 1.4) looking at (0.36, 0, 0.1) -->
    <camera name="task_cam" mode="fixed" pos="1.75 0 1.4" xyaxes="0 1 0 -0.6829 0 0.7305" fovy="45"/>
    <!-- top-down view, centred on the task area -->
    <camera name="top_cam" mode="fixed" pos="0.45 0 2.0" xyaxes="0 1 0 -1 0 0" fovy="45"/>
  </worldbody>
</mujoco>

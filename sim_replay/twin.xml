<!--
  workbench push twin: the MJCF template filled in by workbench.sim.scene (string.Template placeholders).

  Solver settings reproduce Coulomb friction (TWIN.md): elliptic cone, impratio 10, 1 ms step,
  implicitfast. All collisions are explicit <pair>s (every geom has contype = conaffinity = 0), so the
  rock-ground friction (switched between mu_s and mu_k at run time) and the tool-rock friction are
  independent parameters. Geom groups: 1 rock, 2 height field (collides, not ray-cast), 3 ray-cast
  ground (the non-colliding triangle-mesh copy of the height field, or the plane), 4 tool.
  The tool hangs from a mocap body (the arm's push frame: x push axis along the ground, z the ground
  normal) by three slide joints; the push axis is a compliant position actuator capped at the arm's
  force limit, the other two are stiff. The F/T sensor is a force/torque sensor pair on the tool site.
-->
<mujoco model="workbench-push-twin">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="$timestep" integrator="implicitfast" cone="elliptic" impratio="$impratio"
          gravity="0 0 -9.81"/>
  <default>
    <geom contype="0" conaffinity="0"/>
  </default>
  <asset>
$assets
  </asset>
  <worldbody>
$ground
    <body name="rock" pos="0 0 0">
      <freejoint name="rock_free"/>
$rock_geom
    </body>
    <body name="arm_frame" mocap="true" pos="0 0 -50">
      <body name="tool">
        <joint name="tool_push" type="slide" axis="1 0 0"/>
        <joint name="tool_lateral" type="slide" axis="0 1 0"/>
        <joint name="tool_normal" type="slide" axis="0 0 1"/>
        <geom name="tool" type="sphere" size="$tool_radius" mass="$tool_mass" group="4" rgba="0.3 0.3 0.35 1"/>
        <site name="ft" pos="0 0 0"/>
      </body>
    </body>
  </worldbody>
  <contact>
    <pair name="rock_ground" geom1="rock" geom2="ground" condim="3" friction="$mu $mu 0.005 0.0001 0.0001"/>
    <pair name="rock_tool" geom1="rock" geom2="tool" condim="$tool_condim"
          friction="$tool_mu $tool_mu 0.005 0.0001 0.0001"/>
  </contact>
  <actuator>
    <position name="push" joint="tool_push" kp="$kp" kv="$kv" forcerange="-$force_limit $force_limit"/>
    <position name="lateral" joint="tool_lateral" kp="$hold_kp" kv="$hold_kv"/>
    <position name="normal" joint="tool_normal" kp="$hold_kp" kv="$hold_kv"/>
  </actuator>
  <sensor>
    <force name="ft_force" site="ft"/>
    <torque name="ft_torque" site="ft"/>
  </sensor>
</mujoco>

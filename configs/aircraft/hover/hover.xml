<?xml version="1.0"?>
<!--
  hover: the project's own point-mass hover vehicle for JSBSim 1.3.3.

  A 1 kg point mass moved only by forces commanded from Python (sim_bridge/jsbsim_vehicle.py
  is the only module that loads this file):

    m dvz/dt = T - k vz - m g                  (vertical, vz up; T = lift, k = linear drag)
    m dvx/dt = (m / T_hold) (v_set - vx)       (north: the forward-speed hold)

  There is no engine and no aerodynamics: every force is an <external_reactions> force in
  the LOCAL (north-east-down) frame, acting at the CG so it makes no moment. JSBSim works
  in ft, lbf and slugs; the force functions convert, so Python only writes SI values
  (1 N = 0.2248089431 lbf, 1 ft = 0.3048 m). Python sets the integrators to Euler.
-->
<fdm_config name="hover" version="2.0" release="ALPHA">

  <!-- Who wrote it and what it is for. -->
  <fileheader>
    <author>avdm-uav developers</author>
    <filecreationdate>2025-01-01</filecreationdate>
    <version>1</version>
    <description>Point-mass hover vehicle with commanded lift, linear vertical drag and a
      forward force, for visually guided terrain following (paper Table 1: m, k, g).</description>
  </fileheader>

  <!--
    The planet: a non-rotating sphere (no Coriolis or centrifugal terms) whose gravity is
    exactly the paper's g = 9.81 m/s^2 at the surface (the terrain datum, altitude 0).
    GM = g a^2 with a = 20925646.32546 ft (6378137 m) and g = 9.81 / 0.3048 ft/s^2.
    Gravity falls off as g (1 - 2 h / a): 3.1e-7 relative per metre of altitude; the
    "uniform-gravity" force in <external_reactions> cancels that fall-off.
    J2 = 0 and semimajor = semiminor, so latitude is geocentric = geodetic and "sea level"
    is the datum sphere.
  -->
  <planet name="flat-g-sphere">
    <!-- equatorial radius of the sphere, ft -->
    <semimajor_axis unit="FT"> 20925646.32546 </semimajor_axis>
    <!-- polar radius: the same, a sphere -->
    <semiminor_axis unit="FT"> 20925646.32546 </semiminor_axis>
    <!-- no rotation: the Earth-fixed frame is inertial -->
    <rotation_rate unit="RAD/SEC"> 0.0 </rotation_rate>
    <!-- gravitational parameter, ft^3/s^2, chosen for g = 9.81 m/s^2 at the surface -->
    <GM unit="FT3/SEC2"> 1.409327110661454e+16 </GM>
    <!-- no oblateness term -->
    <J2> 0.0 </J2>
  </planet>

  <!-- Reference geometry. Required by JSBSim; unused because there is no aerodynamics. -->
  <metrics>
    <!-- nominal reference area, m^2 (unused) -->
    <wingarea unit="M2"> 0.09 </wingarea>
    <!-- nominal span, m: the 0.3 m frame (unused) -->
    <wingspan unit="M"> 0.3 </wingspan>
    <!-- nominal chord, m (unused) -->
    <chord unit="M"> 0.3 </chord>
    <!-- no tail -->
    <htailarea unit="M2"> 0 </htailarea>
    <htailarm unit="M"> 0 </htailarm>
    <vtailarea unit="M2"> 0 </vtailarea>
    <vtailarm unit="M"> 0 </vtailarm>
    <!-- aerodynamic reference point at the CG (structural frame: x aft, y right, z up) -->
    <location name="AERORP" unit="M">
      <x> 0 </x>
      <y> 0 </y>
      <z> 0 </z>
    </location>
    <!-- pilot eye point at the CG (unused) -->
    <location name="EYEPOINT" unit="M">
      <x> 0 </x>
      <y> 0 </y>
      <z> 0 </z>
    </location>
    <!-- visual reference point at the CG, so reported positions are the CG's -->
    <location name="VRP" unit="M">
      <x> 0 </x>
      <y> 0 </y>
      <z> 0 </z>
    </location>
  </metrics>

  <!--
    Mass: the whole vehicle is one point mass at the structural origin. The empty weight is
    zero and the mass lives in the point mass, whose weight is a writable property
    (inertia/pointmass-weight-lbs[0]) so the Python config can set any mass; the 1.0 kg
    here is the default. The small inertias only keep the (unused) rotational equations
    well posed: all forces act at the CG and the contacts are symmetric.
  -->
  <mass_balance>
    <!-- roll, pitch, yaw moments of inertia, kg m^2 (a 0.3 m, 1 kg frame) -->
    <ixx unit="KG*M2"> 0.01 </ixx>
    <iyy unit="KG*M2"> 0.01 </iyy>
    <izz unit="KG*M2"> 0.02 </izz>
    <!-- no empty weight: the point mass below carries all of it -->
    <emptywt unit="KG"> 0.0 </emptywt>
    <!-- centre of gravity at the structural origin -->
    <location name="CG" unit="M">
      <x> 0 </x>
      <y> 0 </y>
      <z> 0 </z>
    </location>
    <!-- the vehicle's mass, default 1.0 kg, at the CG -->
    <pointmass name="vehicle">
      <weight unit="KG"> 1.0 </weight>
      <location unit="M">
        <x> 0 </x>
        <y> 0 </y>
        <z> 0 </z>
      </location>
    </pointmass>
  </mass_balance>

  <!--
    Four skid contacts at the corners of a 0.3 m square, 0.05 m below the CG. Stiffness
    1000 N/m and damping 40 N/m/s per contact were stable for 1 kg (SIM-NOTES); at rest the
    four springs compress by m g / 4000 N/m = 2.5 mm. No friction: the vehicle is a point
    mass and touching the ground ends a run, so the contacts only stop it sinking.
  -->
  <ground_reactions>
    <!-- front left -->
    <contact type="BOGEY" name="front-left">
      <!-- position in the structural frame (x aft, y right, z up), m -->
      <location unit="M">
        <x> -0.15 </x>
        <y> -0.15 </y>
        <z> -0.05 </z>
      </location>
      <!-- frictionless -->
      <static_friction> 0 </static_friction>
      <dynamic_friction> 0 </dynamic_friction>
      <rolling_friction> 0 </rolling_friction>
      <!-- spring stiffness, N/m -->
      <spring_coeff unit="N/M"> 1000 </spring_coeff>
      <!-- damping, N/(m/s) -->
      <damping_coeff unit="N/M/SEC"> 40 </damping_coeff>
      <!-- a fixed skid: no steering, no brakes, not retractable -->
      <max_steer unit="DEG"> 0 </max_steer>
      <brake_group> NONE </brake_group>
      <retractable> 0 </retractable>
    </contact>
    <!-- front right: as front left, mirrored -->
    <contact type="BOGEY" name="front-right">
      <location unit="M">
        <x> -0.15 </x>
        <y> 0.15 </y>
        <z> -0.05 </z>
      </location>
      <static_friction> 0 </static_friction>
      <dynamic_friction> 0 </dynamic_friction>
      <rolling_friction> 0 </rolling_friction>
      <spring_coeff unit="N/M"> 1000 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 40 </damping_coeff>
      <max_steer unit="DEG"> 0 </max_steer>
      <brake_group> NONE </brake_group>
      <retractable> 0 </retractable>
    </contact>
    <!-- rear left: as front left, moved aft -->
    <contact type="BOGEY" name="rear-left">
      <location unit="M">
        <x> 0.15 </x>
        <y> -0.15 </y>
        <z> -0.05 </z>
      </location>
      <static_friction> 0 </static_friction>
      <dynamic_friction> 0 </dynamic_friction>
      <rolling_friction> 0 </rolling_friction>
      <spring_coeff unit="N/M"> 1000 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 40 </damping_coeff>
      <max_steer unit="DEG"> 0 </max_steer>
      <brake_group> NONE </brake_group>
      <retractable> 0 </retractable>
    </contact>
    <!-- rear right: as front right, moved aft -->
    <contact type="BOGEY" name="rear-right">
      <location unit="M">
        <x> 0.15 </x>
        <y> 0.15 </y>
        <z> -0.05 </z>
      </location>
      <static_friction> 0 </static_friction>
      <dynamic_friction> 0 </dynamic_friction>
      <rolling_friction> 0 </rolling_friction>
      <spring_coeff unit="N/M"> 1000 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 40 </damping_coeff>
      <max_steer unit="DEG"> 0 </max_steer>
      <brake_group> NONE </brake_group>
      <retractable> 0 </retractable>
    </contact>
  </ground_reactions>

  <!-- No engines: lift is an external force commanded from Python. -->
  <propulsion/>

  <!-- No aerodynamic coefficients: the only drag is the linear vertical drag below. -->
  <aerodynamics/>

  <!--
    The forces, all in the LOCAL frame (x north, y east, z down) at the CG, so none makes a
    moment. A force driven by a <function> has no magnitude property of its own; the sum of
    the external forces is readable as forces/fbx-external-lbs etc. (body frame).

    Timing: JSBSim integrates the state first and evaluates these functions afterwards, at
    the new state; the next step integrates with them. So each force is the Euler value at
    the start of the step that uses it (drag -k v_n, speed hold from v_n, gravity at x_n).
    A command written before run() only acts in the step after; the Python side handles
    that (see sim_bridge/jsbsim_vehicle.py).
  -->
  <external_reactions>
    <!-- Inputs, declared so that they exist before the first step. Python writes the first
         three; the defaults are the paper's values (Table 1). -->
    <!-- commanded lift T, N, upward (Python clamps it to >= 0) -->
    <property value="0.0"> fcs/lift-cmd-n </property>
    <!-- linear vertical drag coefficient k, N/(m/s) -->
    <property value="0.1"> fcs/drag-k-n-per-m-s </property>
    <!-- forward-speed hold: setpoint, m/s north -->
    <property value="3.0"> fcs/forward-speed-cmd-m-s </property>
    <!-- forward-speed hold: gain m / T_hold, N/(m/s); default 1 kg / 0.3 s -->
    <property value="3.3333333333333335"> fcs/speed-hold-gain-n-per-m-s </property>
    <!-- the uniform gravity the vehicle feels, m/s^2 (paper Table 1); Python reads it and
         checks it against its config, it never writes it -->
    <property value="9.81"> fcs/uniform-gravity-m-s2 </property>

    <!-- lift: T along -z (up), N -> lbf -->
    <force name="lift" frame="LOCAL">
      <function>
        <product>
          <property> fcs/lift-cmd-n </property>
          <value> 0.2248089430997105 </value>
        </product>
      </function>
      <!-- at the CG -->
      <location unit="M">
        <x> 0 </x>
        <y> 0 </y>
        <z> 0 </z>
      </location>
      <!-- up -->
      <direction>
        <x> 0 </x>
        <y> 0 </y>
        <z> -1 </z>
      </direction>
    </force>

    <!-- vertical drag: -k v_down along +z (down); ft/s -> m/s (0.3048), N -> lbf -->
    <force name="vertical-drag" frame="LOCAL">
      <function>
        <product>
          <value> -1.0 </value>
          <property> fcs/drag-k-n-per-m-s </property>
          <property> velocities/v-down-fps </property>
          <value> 0.3048 </value>
          <value> 0.2248089430997105 </value>
        </product>
      </function>
      <!-- at the CG -->
      <location unit="M">
        <x> 0 </x>
        <y> 0 </y>
        <z> 0 </z>
      </location>
      <!-- down (a negative value pushes up, i.e. against a descent) -->
      <direction>
        <x> 0 </x>
        <y> 0 </y>
        <z> 1 </z>
      </direction>
    </force>

    <!-- forward-speed hold: F = (m / T_hold) (v_set - v_north) along +x (north); the
         speed is converted ft/s -> m/s and the force N -> lbf -->
    <force name="speed-hold" frame="LOCAL">
      <function>
        <product>
          <property> fcs/speed-hold-gain-n-per-m-s </property>
          <difference>
            <property> fcs/forward-speed-cmd-m-s </property>
            <product>
              <property> velocities/v-north-fps </property>
              <value> 0.3048 </value>
            </product>
          </difference>
          <value> 0.2248089430997105 </value>
        </product>
      </function>
      <!-- at the CG -->
      <location unit="M">
        <x> 0 </x>
        <y> 0 </y>
        <z> 0 </z>
      </location>
      <!-- north -->
      <direction>
        <x> 1 </x>
        <y> 0 </y>
        <z> 0 </z>
      </direction>
    </force>

    <!-- uniform gravity: the planet's gravity falls off as GM / r^2 (3.1e-7 of g per metre
         of altitude); this adds m (g_uniform - g_planet) downward, so the vehicle feels
         exactly fcs/uniform-gravity-m-s2 at every altitude, as in the paper's model. The
         term is below 1e-5 N for a 1 kg vehicle under 3 m. accelerations/gravity-ft_sec2
         is the planet's value at the start of the step. slug * ft/s^2 = lbf. -->
    <force name="uniform-gravity" frame="LOCAL">
      <function>
        <product>
          <property> inertia/mass-slugs </property>
          <difference>
            <product>
              <property> fcs/uniform-gravity-m-s2 </property>
              <value> 3.280839895013123 </value>
            </product>
            <property> accelerations/gravity-ft_sec2 </property>
          </difference>
        </product>
      </function>
      <!-- at the CG -->
      <location unit="M">
        <x> 0 </x>
        <y> 0 </y>
        <z> 0 </z>
      </location>
      <!-- down -->
      <direction>
        <x> 0 </x>
        <y> 0 </y>
        <z> 1 </z>
      </direction>
    </force>
  </external_reactions>

</fdm_config>

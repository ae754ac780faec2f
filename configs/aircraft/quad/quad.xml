<?xml version="1.0"?>
<!--
  quad: the project's rigid-body multirotor for JSBSim 1.3.3.

  A 6-DoF rigid body moved only by forces and moments from Python (sim_bridge/jsbsim_vehicle.py,
  JSBSimMultirotor, is the only code that loads this file):

    m dv/dt = R (0, 0, -T) + D v_air + m g              (T: the rotors' collective thrust)
    J dw/dt = M - c_w w + k_f (-v_air, u_air, 0) - w x J w   (M: the rotors' moments)

  with D = -diag(c_h, c_h, c_v) the linear rotor drag on the AIR-RELATIVE velocity in body
  axes v_air = (u_air, v_air, w_air) (velocities/u-aero-fps etc., which include JSBSim's wind,
  gusts and turbulence), c_w an optional angular damping and k_f an optional rotor-flapping
  moment (both 0 by default). Python lags T and M by the rotor time constant and writes
  them (already lagged) as properties; the force functions here only convert units.

  Frames: forces and moments are in the BODY frame (x forward, y right, z down); locations in
  JSBSim's structural frame (x aft, y right, z up), all at the CG. JSBSim works in ft, lbf and
  slugs (1 N = 0.2248089431 lbf, 1 N m = 0.7375621493 lbf ft, 1 ft = 0.3048 m). Python sets
  the integrators (see sim_bridge/jsbsim_vehicle.py) and the mass and inertia (through the
  point masses below).
-->
<fdm_config name="quad" version="2.0" release="ALPHA">

  <!-- Who wrote it and what it is for. -->
  <fileheader>
    <author>avdm-uav developers</author>
    <filecreationdate>2025-01-01</filecreationdate>
    <version>1</version>
    <description>Rigid-body quadrotor with commanded collective thrust and body moments, linear
      drag on the air-relative velocity, four skids with friction, for visually guided terrain
      following flown by a PX4-like cascade.</description>
  </fileheader>

  <!--
    The planet: as hover.xml, a non-rotating sphere (no Coriolis or centrifugal terms) whose
    gravity is exactly g = 9.81 m/s^2 at the surface (the terrain datum, altitude 0).
    GM = g a^2 with a = 20925646.32546 ft (6378137 m) and g = 9.81 / 0.3048 ft/s^2. Its
    fall-off with height (3.1e-7 of g per metre) is cancelled by the "uniform-gravity" force
    below. J2 = 0 and semimajor = semiminor: latitude is geocentric = geodetic and "sea level"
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

  <!-- Reference geometry. Required by JSBSim; there are no aerodynamic coefficients. The
       wingspan is the one JSBSim's turbulence uses for its rotational gusts (unused here:
       the moments use the body rates, not the air-relative rates). -->
  <metrics>
    <!-- nominal reference area, m^2 (unused) -->
    <wingarea unit="M2"> 0.09 </wingarea>
    <!-- nominal span, m: the 0.3 m frame -->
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
    <!-- pilot eye point at the CG: accelerations/a-pilot-* would be the CG's -->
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
    Mass and inertia: no empty weight and no base inertia; seven point masses carry both.
    JSBSim's inertia tensor is read-only, but point-mass weights and locations are writable
    (inertia/pointmass-weight-lbs[i], inertia/pointmass-location-{X,Y,Z}-inches[i]) and JSBSim
    recomputes the CG and the tensor from them at every step. So Python sets any mass and
    diagonal inertia: a quarter of the mass at the CG, and three symmetric pairs (each pair a
    quarter of the mass, m/8 per point) on the x, y and z axes at distances a, b, c with

      Ixx = (m/4) (b^2 + c^2),  Iyy = (m/4) (a^2 + c^2),  Izz = (m/4) (a^2 + b^2).

    The symmetric pairs keep the CG at the origin and the products of inertia zero. The values
    here are the defaults: m = 1 kg, Ixx = Iyy = 0.01, Izz = 0.02 kg m^2 (a = b = 0.2 m,
    c = 0). Python reads the tensor back and checks it against its config.
  -->
  <mass_balance>
    <!-- no base inertia: the point masses carry it all -->
    <ixx unit="KG*M2"> 0 </ixx>
    <iyy unit="KG*M2"> 0 </iyy>
    <izz unit="KG*M2"> 0 </izz>
    <!-- no empty weight -->
    <emptywt unit="KG"> 0.0 </emptywt>
    <!-- centre of gravity at the structural origin -->
    <location name="CG" unit="M">
      <x> 0 </x>
      <y> 0 </y>
      <z> 0 </z>
    </location>
    <!-- [0] a quarter of the mass at the CG -->
    <pointmass name="centre">
      <weight unit="KG"> 0.25 </weight>
      <location unit="M"> <x> 0 </x> <y> 0 </y> <z> 0 </z> </location>
    </pointmass>
    <!-- [1], [2] the x pair (structural x is aft; the pair is symmetric) -->
    <pointmass name="x-plus">
      <weight unit="KG"> 0.125 </weight>
      <location unit="M"> <x> 0.2 </x> <y> 0 </y> <z> 0 </z> </location>
    </pointmass>
    <pointmass name="x-minus">
      <weight unit="KG"> 0.125 </weight>
      <location unit="M"> <x> -0.2 </x> <y> 0 </y> <z> 0 </z> </location>
    </pointmass>
    <!-- [3], [4] the y pair -->
    <pointmass name="y-plus">
      <weight unit="KG"> 0.125 </weight>
      <location unit="M"> <x> 0 </x> <y> 0.2 </y> <z> 0 </z> </location>
    </pointmass>
    <pointmass name="y-minus">
      <weight unit="KG"> 0.125 </weight>
      <location unit="M"> <x> 0 </x> <y> -0.2 </y> <z> 0 </z> </location>
    </pointmass>
    <!-- [5], [6] the z pair -->
    <pointmass name="z-plus">
      <weight unit="KG"> 0.125 </weight>
      <location unit="M"> <x> 0 </x> <y> 0 </y> <z> 0 </z> </location>
    </pointmass>
    <pointmass name="z-minus">
      <weight unit="KG"> 0.125 </weight>
      <location unit="M"> <x> 0 </x> <y> 0 </y> <z> 0 </z> </location>
    </pointmass>
  </mass_balance>

  <!--
    Four skids at the corners of a 0.3 m square, 0.05 m below the CG. STRUCTURE contacts:
    their friction is the same in every direction (a BOGEY is a wheel that rolls freely along
    its x axis). While a skid does not slide JSBSim holds it with static friction (a
    constraint, up to static_friction times the normal force), so a landed vehicle does not
    creep; a sliding skid feels dynamic_friction. Stiffness 1000 N/m and damping 40 N/m/s per
    contact, as hover.xml (stable for 1 kg at 1 kHz; at rest the four springs compress by
    m g / 4000 N/m = 2.5 mm). The vehicle can tip over a skid: nothing holds it level but its
    weight.
  -->
  <ground_reactions>
    <!-- front left -->
    <contact type="STRUCTURE" name="front-left">
      <!-- position in the structural frame (x aft, y right, z up), m -->
      <location unit="M">
        <x> -0.15 </x>
        <y> -0.15 </y>
        <z> -0.05 </z>
      </location>
      <!-- friction coefficients: holding, sliding -->
      <static_friction> 0.8 </static_friction>
      <dynamic_friction> 0.6 </dynamic_friction>
      <!-- spring stiffness, N/m -->
      <spring_coeff unit="N/M"> 1000 </spring_coeff>
      <!-- damping, N/(m/s) -->
      <damping_coeff unit="N/M/SEC"> 40 </damping_coeff>
    </contact>
    <!-- front right: as front left, mirrored -->
    <contact type="STRUCTURE" name="front-right">
      <location unit="M">
        <x> -0.15 </x>
        <y> 0.15 </y>
        <z> -0.05 </z>
      </location>
      <static_friction> 0.8 </static_friction>
      <dynamic_friction> 0.6 </dynamic_friction>
      <spring_coeff unit="N/M"> 1000 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 40 </damping_coeff>
    </contact>
    <!-- rear left: as front left, moved aft -->
    <contact type="STRUCTURE" name="rear-left">
      <location unit="M">
        <x> 0.15 </x>
        <y> -0.15 </y>
        <z> -0.05 </z>
      </location>
      <static_friction> 0.8 </static_friction>
      <dynamic_friction> 0.6 </dynamic_friction>
      <spring_coeff unit="N/M"> 1000 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 40 </damping_coeff>
    </contact>
    <!-- rear right: as front right, moved aft -->
    <contact type="STRUCTURE" name="rear-right">
      <location unit="M">
        <x> 0.15 </x>
        <y> 0.15 </y>
        <z> -0.05 </z>
      </location>
      <static_friction> 0.8 </static_friction>
      <dynamic_friction> 0.6 </dynamic_friction>
      <spring_coeff unit="N/M"> 1000 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 40 </damping_coeff>
    </contact>
  </ground_reactions>

  <!-- No engines: thrust and moments are external reactions commanded from Python. -->
  <propulsion/>

  <!-- No aerodynamic coefficients: the rotor drag below is the only aerodynamic force. -->
  <aerodynamics/>

  <!--
    Forces and moments, at the CG. A reaction driven by a <function> has no magnitude property
    of its own; the sums are readable as forces/fbx-external-lbs and moments/l-external-lbsft
    etc. (body frame).

    Timing: JSBSim integrates the state first and evaluates these functions afterwards, at the
    new state; the next step integrates with them. So each force is the explicit-Euler value
    at the start of the step that uses it. Python writes the lagged thrust and moments of the
    NEXT step's start before each run() (see sim_bridge/jsbsim_vehicle.py).
  -->
  <external_reactions>
    <!-- Inputs, declared so that they exist before the first step. -->
    <!-- collective thrust T (after the rotor lag), N, along body -z -->
    <property value="0.0"> fcs/thrust-n </property>
    <!-- body moments (after the rotor lag), N m: roll about x, pitch about y, yaw about z -->
    <property value="0.0"> fcs/roll-moment-n-m </property>
    <property value="0.0"> fcs/pitch-moment-n-m </property>
    <property value="0.0"> fcs/yaw-moment-n-m </property>
    <!-- linear drag on the air-relative body velocity: horizontal (body x and y) and
         vertical (body z) coefficients, N/(m/s) -->
    <property value="0.3"> fcs/drag-horizontal-n-per-m-s </property>
    <property value="0.1"> fcs/drag-vertical-n-per-m-s </property>
    <!-- angular damping on the body rates (rotor drag), N m/(rad/s), the same on all axes -->
    <property value="0.0"> fcs/angular-drag-n-m-per-rad-s </property>
    <!-- rotor flapping (blowback): the discs tilt away from the relative wind, a moment
         proportional to the horizontal air-relative body velocity, N m/(m/s): nose up for
         air from ahead (u_air > 0), roll left for air from the right (v_air > 0) -->
    <property value="0.0"> fcs/flapping-n-m-per-m-s </property>
    <!-- the uniform gravity the vehicle feels, m/s^2; Python reads it and checks it against
         its config, it never writes it -->
    <property value="9.81"> fcs/uniform-gravity-m-s2 </property>

    <!-- thrust: T along body -z, N -> lbf -->
    <force name="thrust" frame="BODY">
      <function>
        <product>
          <property> fcs/thrust-n </property>
          <value> 0.2248089430997105 </value>
        </product>
      </function>
      <location unit="M"> <x> 0 </x> <y> 0 </y> <z> 0 </z> </location>
      <direction> <x> 0 </x> <y> 0 </y> <z> -1 </z> </direction>
    </force>

    <!-- drag along body x: -c_h u_air; ft/s -> m/s (0.3048), N -> lbf -->
    <force name="drag-x" frame="BODY">
      <function>
        <product>
          <value> -0.06852176585679176 </value>  <!-- 0.3048 * 0.2248089430997105 -->
          <property> fcs/drag-horizontal-n-per-m-s </property>
          <property> velocities/u-aero-fps </property>
        </product>
      </function>
      <location unit="M"> <x> 0 </x> <y> 0 </y> <z> 0 </z> </location>
      <direction> <x> 1 </x> <y> 0 </y> <z> 0 </z> </direction>
    </force>

    <!-- drag along body y: -c_h v_air -->
    <force name="drag-y" frame="BODY">
      <function>
        <product>
          <value> -0.06852176585679176 </value>
          <property> fcs/drag-horizontal-n-per-m-s </property>
          <property> velocities/v-aero-fps </property>
        </product>
      </function>
      <location unit="M"> <x> 0 </x> <y> 0 </y> <z> 0 </z> </location>
      <direction> <x> 0 </x> <y> 1 </y> <z> 0 </z> </direction>
    </force>

    <!-- drag along body z: -c_v w_air -->
    <force name="drag-z" frame="BODY">
      <function>
        <product>
          <value> -0.06852176585679176 </value>
          <property> fcs/drag-vertical-n-per-m-s </property>
          <property> velocities/w-aero-fps </property>
        </product>
      </function>
      <location unit="M"> <x> 0 </x> <y> 0 </y> <z> 0 </z> </location>
      <direction> <x> 0 </x> <y> 0 </y> <z> 1 </z> </direction>
    </force>

    <!-- uniform gravity: m (g_uniform - g_planet) downward, so the vehicle feels exactly
         fcs/uniform-gravity-m-s2 at every altitude. Unlike hover.xml (which reads
         accelerations/gravity-ft_sec2, still the value of the step before when this runs),
         g_planet = GM / r^2 is computed here at the new position, with the planet's GM above,
         so the sum is g_uniform to rounding even while the vehicle climbs or falls.
         slug * ft/s^2 = lbf. -->
    <force name="uniform-gravity" frame="LOCAL">
      <function>
        <product>
          <property> inertia/mass-slugs </property>
          <difference>
            <product>
              <property> fcs/uniform-gravity-m-s2 </property>
              <value> 3.280839895013123 </value>
            </product>
            <quotient>
              <value> 1.409327110661454e+16 </value>
              <pow>
                <property> position/radius-to-vehicle-ft </property>
                <value> 2 </value>
              </pow>
            </quotient>
          </difference>
        </product>
      </function>
      <location unit="M"> <x> 0 </x> <y> 0 </y> <z> 0 </z> </location>
      <direction> <x> 0 </x> <y> 0 </y> <z> 1 </z> </direction>
    </force>

    <!-- roll moment: L - c_w p - k_f v_air about body x; N m -> lbf ft (0.7375621492772654),
         ft/s -> m/s (0.3048) -->
    <moment name="roll" frame="BODY" unit="LBSFT">
      <function>
        <product>
          <value> 0.7375621492772654 </value>
          <difference>
            <property> fcs/roll-moment-n-m </property>
            <sum>
              <product>
                <property> fcs/angular-drag-n-m-per-rad-s </property>
                <property> velocities/p-rad_sec </property>
              </product>
              <product>
                <property> fcs/flapping-n-m-per-m-s </property>
                <property> velocities/v-aero-fps </property>
                <value> 0.3048 </value>
              </product>
            </sum>
          </difference>
        </product>
      </function>
      <direction> <x> 1 </x> <y> 0 </y> <z> 0 </z> </direction>
    </moment>

    <!-- pitch moment: M - c_w q + k_f u_air about body y (positive: nose up) -->
    <moment name="pitch" frame="BODY" unit="LBSFT">
      <function>
        <product>
          <value> 0.7375621492772654 </value>
          <sum>
            <property> fcs/pitch-moment-n-m </property>
            <product>
              <value> -1.0 </value>
              <property> fcs/angular-drag-n-m-per-rad-s </property>
              <property> velocities/q-rad_sec </property>
            </product>
            <product>
              <property> fcs/flapping-n-m-per-m-s </property>
              <property> velocities/u-aero-fps </property>
              <value> 0.3048 </value>
            </product>
          </sum>
        </product>
      </function>
      <direction> <x> 0 </x> <y> 1 </y> <z> 0 </z> </direction>
    </moment>

    <!-- yaw moment: N - c_w r about body z (positive: nose right) -->
    <moment name="yaw" frame="BODY" unit="LBSFT">
      <function>
        <product>
          <value> 0.7375621492772654 </value>
          <difference>
            <property> fcs/yaw-moment-n-m </property>
            <product>
              <property> fcs/angular-drag-n-m-per-rad-s </property>
              <property> velocities/r-rad_sec </property>
            </product>
          </difference>
        </product>
      </function>
      <direction> <x> 0 </x> <y> 0 </y> <z> 1 </z> </direction>
    </moment>
  </external_reactions>

</fdm_config>

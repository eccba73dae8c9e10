<?xml version="1.0"?>
<!--
  The Aerosonde small fixed-wing UAV, written for JSBSim from the airframe data of
  R. W. Beard and T. W. McLain, "Small Unmanned Aircraft: Theory and Practice", Princeton
  University Press, 2012: appendix E, table E.2 (mass, inertias, geometry, aerodynamic
  coefficients, propeller model) with the models of chapter 4:

    lift     C_L(alpha) = (1 - sigma(alpha)) (C_L0 + C_La alpha)
                          + sigma(alpha) 2 sign(alpha) sin^2(alpha) cos(alpha)        (4.9)
             sigma(alpha) = (1 + e^(-M (alpha - a0)) + e^(M (alpha + a0)))
                            / ((1 + e^(-M (alpha - a0))) (1 + e^(M (alpha + a0))))    (4.10)
    drag     C_D(alpha) = C_Dp + (C_L0 + C_La alpha)^2 / (pi e AR)                   (4.11)
    thrust   F_p = 1/2 rho S_prop C_prop ((k_motor delta_t)^2 - V_a^2)   along body x   (4.18)
    moments  C_l, C_m, C_n linear in beta, alpha, the rates (b/2V_a p, c/2V_a q, b/2V_a r)
             and the surfaces (4.12-4.15), about the centre of gravity.

  The mass is table E.2's 13.5 kg (the book's errata revise it to 25 kg; not used here).
  The book's propeller torque (k_T_P = 0) is zero. Lift and drag act in JSBSim's wind axes
  (the book's stability axes rotated by the sideslip beta), side force and moments in body
  axes. Signs as the book: delta_e > 0 pitches nose down (C_m_de < 0), delta_a > 0 rolls
  right (C_l_da > 0), delta_r > 0 yaws left (C_n_dr < 0).
-->
<fdm_config name="aerosonde" version="2.0" release="BETA"
            xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance"
            xsi:noNamespaceSchemaLocation="http://jsbsim.sourceforge.net/JSBSim.xsd">

  <fileheader>
    <author>nbo_casadi</author>
    <description>Aerosonde UAV from Beard and McLain (2012), appendix E</description>
    <reference refID="BeardMcLain2012" author="R. W. Beard, T. W. McLain"
               title="Small Unmanned Aircraft: Theory and Practice" date="2012"/>
  </fileheader>

  <metrics>
    <wingarea unit="M2"> 0.55 </wingarea>
    <wingspan unit="M"> 2.8956 </wingspan>
    <chord unit="M"> 0.18994 </chord>
    <htailarea unit="M2"> 0 </htailarea>
    <htailarm unit="M"> 0 </htailarm>
    <vtailarea unit="M2"> 0 </vtailarea>
    <vtailarm unit="M"> 0 </vtailarm>
    <location name="AERORP" unit="M"> <x> 0 </x> <y> 0 </y> <z> 0 </z> </location>
    <location name="EYEPOINT" unit="M"> <x> 0 </x> <y> 0 </y> <z> 0 </z> </location>
    <location name="VRP" unit="M"> <x> 0 </x> <y> 0 </y> <z> 0 </z> </location>
  </metrics>

  <mass_balance>
    <ixx unit="KG*M2"> 0.8244 </ixx>
    <iyy unit="KG*M2"> 1.135 </iyy>
    <izz unit="KG*M2"> 1.759 </izz>
    <!-- J_xz = integral of x z dm (Beard and McLain, 3.3); JSBSim negates it in the tensor -->
    <ixz unit="KG*M2"> 0.1204 </ixz>
    <emptywt unit="KG"> 13.5 </emptywt>
    <location name="CG" unit="M"> <x> 0 </x> <y> 0 </y> <z> 0 </z> </location>
  </mass_balance>

  <ground_reactions>
    <!-- skids for a start on the ground only; the guidance flies it in the air -->
    <contact type="STRUCTURE" name="NOSE">
      <location unit="M"> <x> -0.6 </x> <y> 0 </y> <z> -0.15 </z> </location>
      <static_friction> 0.8 </static_friction> <dynamic_friction> 0.5 </dynamic_friction>
      <spring_coeff unit="N/M"> 2000 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 200 </damping_coeff>
    </contact>
    <contact type="STRUCTURE" name="LEFT_WING">
      <location unit="M"> <x> 0.3 </x> <y> -1.4 </y> <z> -0.1 </z> </location>
      <static_friction> 0.8 </static_friction> <dynamic_friction> 0.5 </dynamic_friction>
      <spring_coeff unit="N/M"> 2000 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 200 </damping_coeff>
    </contact>
    <contact type="STRUCTURE" name="RIGHT_WING">
      <location unit="M"> <x> 0.3 </x> <y> 1.4 </y> <z> -0.1 </z> </location>
      <static_friction> 0.8 </static_friction> <dynamic_friction> 0.5 </dynamic_friction>
      <spring_coeff unit="N/M"> 2000 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 200 </damping_coeff>
    </contact>
  </ground_reactions>

  <external_reactions>
    <property value="0"> fcs/throttle-norm </property>
    <!-- (4.18): 1/2 rho S_prop C_prop ((k_motor delta_t)^2 - V_a^2), S_prop = 0.2027 m^2
         = 2.18184 ft^2, k_motor = 80 m/s = 262.467 ft/s, C_prop = 1: slug/ft^3 ft^2 ft^2/s^2
         = lbf -->
    <force name="propeller" frame="BODY">
      <function>
        <product>
          <value> 0.5 </value>
          <property> atmosphere/rho-slugs_ft3 </property>
          <value> 2.18184 </value>
          <difference>
            <pow>
              <product>
                <value> 262.467 </value>
                <property> fcs/throttle-norm </property>
              </product>
              <value> 2 </value>
            </pow>
            <pow> <property> velocities/vt-fps </property> <value> 2 </value> </pow>
          </difference>
        </product>
      </function>
      <location unit="M"> <x> 0 </x> <y> 0 </y> <z> 0 </z> </location>
      <direction> <x> 1 </x> <y> 0 </y> <z> 0 </z> </direction>
    </force>
  </external_reactions>

  <flight_control name="aerosonde">
    <!-- commands in [-1, 1] to surface angles; 25 deg = 0.43633 rad full travel -->
    <channel name="surfaces">
      <pure_gain name="elevator">
        <input> fcs/elevator-cmd-norm </input>
        <gain> 0.43633 </gain>
        <clipto> <min> -0.43633 </min> <max> 0.43633 </max> </clipto>
        <output> fcs/elevator-pos-rad </output>
      </pure_gain>
      <pure_gain name="aileron">
        <input> fcs/aileron-cmd-norm </input>
        <gain> 0.43633 </gain>
        <clipto> <min> -0.43633 </min> <max> 0.43633 </max> </clipto>
        <output> fcs/left-aileron-pos-rad </output>
      </pure_gain>
      <pure_gain name="rudder">
        <input> fcs/rudder-cmd-norm </input>
        <gain> 0.43633 </gain>
        <clipto> <min> -0.43633 </min> <max> 0.43633 </max> </clipto>
        <output> fcs/rudder-pos-rad </output>
      </pure_gain>
    </channel>
  </flight_control>

  <aerodynamics>
    <function name="aero/aerosonde/linear-lift">
      <description> C_L0 + C_La alpha </description>
      <sum>
        <value> 0.28 </value>
        <product> <value> 3.45 </value> <property> aero/alpha-rad </property> </product>
      </sum>
    </function>

    <function name="aero/aerosonde/sigma">
      <description> the blending function (4.10): 0 attached, 1 stalled </description>
      <quotient>
        <sum>
          <value> 1 </value>
          <exp> <product> <value> -50 </value>
            <difference> <property> aero/alpha-rad </property> <value> 0.4712 </value> </difference>
          </product> </exp>
          <exp> <product> <value> 50 </value>
            <sum> <property> aero/alpha-rad </property> <value> 0.4712 </value> </sum>
          </product> </exp>
        </sum>
        <product>
          <sum>
            <value> 1 </value>
            <exp> <product> <value> -50 </value>
              <difference> <property> aero/alpha-rad </property> <value> 0.4712 </value> </difference>
            </product> </exp>
          </sum>
          <sum>
            <value> 1 </value>
            <exp> <product> <value> 50 </value>
              <sum> <property> aero/alpha-rad </property> <value> 0.4712 </value> </sum>
            </product> </exp>
          </sum>
        </product>
      </quotient>
    </function>

    <axis name="LIFT">
      <function name="aero/force/lift">
        <description> q S (C_L(alpha) + C_L_de delta_e), C_L_q = 0 </description>
        <product>
          <property> aero/qbar-psf </property>
          <property> metrics/Sw-sqft </property>
          <sum>
            <product>
              <difference> <value> 1 </value> <property> aero/aerosonde/sigma </property> </difference>
              <property> aero/aerosonde/linear-lift </property>
            </product>
            <product>
              <property> aero/aerosonde/sigma </property>
              <value> 2 </value>
              <sign> <property> aero/alpha-rad </property> </sign>
              <pow> <sin> <property> aero/alpha-rad </property> </sin> <value> 2 </value> </pow>
              <cos> <property> aero/alpha-rad </property> </cos>
            </product>
            <product> <value> -0.36 </value> <property> fcs/elevator-pos-rad </property> </product>
          </sum>
        </product>
      </function>
    </axis>

    <axis name="DRAG">
      <function name="aero/force/drag">
        <description> q S (C_Dp + (C_L0 + C_La alpha)^2 / (pi e AR)), e = 0.9, AR = b^2 / S
                      = 15.2445: pi e AR = 43.1037 </description>
        <product>
          <property> aero/qbar-psf </property>
          <property> metrics/Sw-sqft </property>
          <sum>
            <value> 0.0437 </value>
            <quotient>
              <pow> <property> aero/aerosonde/linear-lift </property> <value> 2 </value> </pow>
              <value> 43.1037 </value>
            </quotient>
          </sum>
        </product>
      </function>
    </axis>

    <axis name="SIDE">
      <function name="aero/force/side">
        <description> q S (C_Y_beta beta + C_Y_dr delta_r) (C_Y_0, C_Y_p, C_Y_r, C_Y_da = 0) </description>
        <product>
          <property> aero/qbar-psf </property>
          <property> metrics/Sw-sqft </property>
          <sum>
            <product> <value> -0.98 </value> <property> aero/beta-rad </property> </product>
            <product> <value> -0.17 </value> <property> fcs/rudder-pos-rad </property> </product>
          </sum>
        </product>
      </function>
    </axis>

    <axis name="ROLL">
      <function name="aero/moment/roll">
        <description> q S b (C_l_beta beta + C_l_p b/2V p + C_l_r b/2V r + C_l_da da + C_l_dr dr) </description>
        <product>
          <property> aero/qbar-psf </property>
          <property> metrics/Sw-sqft </property>
          <property> metrics/bw-ft </property>
          <sum>
            <product> <value> -0.12 </value> <property> aero/beta-rad </property> </product>
            <product> <value> -0.26 </value> <property> aero/bi2vel </property>
                      <property> velocities/p-aero-rad_sec </property> </product>
            <product> <value> 0.14 </value> <property> aero/bi2vel </property>
                      <property> velocities/r-aero-rad_sec </property> </product>
            <product> <value> 0.08 </value> <property> fcs/left-aileron-pos-rad </property> </product>
            <product> <value> 0.105 </value> <property> fcs/rudder-pos-rad </property> </product>
          </sum>
        </product>
      </function>
    </axis>

    <axis name="PITCH">
      <function name="aero/moment/pitch">
        <description> q S c (C_m0 + C_m_alpha alpha + C_m_q c/2V q + C_m_de de) </description>
        <product>
          <property> aero/qbar-psf </property>
          <property> metrics/Sw-sqft </property>
          <property> metrics/cbarw-ft </property>
          <sum>
            <value> -0.02338 </value>
            <product> <value> -0.38 </value> <property> aero/alpha-rad </property> </product>
            <product> <value> -3.6 </value> <property> aero/ci2vel </property>
                      <property> velocities/q-aero-rad_sec </property> </product>
            <product> <value> -0.5 </value> <property> fcs/elevator-pos-rad </property> </product>
          </sum>
        </product>
      </function>
    </axis>

    <axis name="YAW">
      <function name="aero/moment/yaw">
        <description> q S b (C_n_beta beta + C_n_p b/2V p + C_n_r b/2V r + C_n_da da + C_n_dr dr) </description>
        <product>
          <property> aero/qbar-psf </property>
          <property> metrics/Sw-sqft </property>
          <property> metrics/bw-ft </property>
          <sum>
            <product> <value> 0.25 </value> <property> aero/beta-rad </property> </product>
            <product> <value> 0.022 </value> <property> aero/bi2vel </property>
                      <property> velocities/p-aero-rad_sec </property> </product>
            <product> <value> -0.35 </value> <property> aero/bi2vel </property>
                      <property> velocities/r-aero-rad_sec </property> </product>
            <product> <value> 0.06 </value> <property> fcs/left-aileron-pos-rad </property> </product>
            <product> <value> -0.032 </value> <property> fcs/rudder-pos-rad </property> </product>
          </sum>
        </product>
      </function>
    </axis>
  </aerodynamics>
</fdm_config>

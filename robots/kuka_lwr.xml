<!--
  KUKA Light-Weight Robot (LWR III / LWR4+) reduced to the 6 DOF of Buchli et al. (2011), "Learning Variable
  Impedance Control", Section 5.1.2 (Experiment 2: end-effector via-point [0.7 0.3 0.1] m at t = 0.5 s,
  1.0 s at 500 Hz, initial gains K_P = [60 60 60 60 25 6] Nm/rad), as a MuJoCo / MJX model.

  CONVENTIONS (compiler angle="radian"; world z up; the base site is the world origin, on the mounting plane)
    Joints GA1..GA6 are KUKA's A1, A2, A3, A4, A5, A6 (the paper calls the second one GA2). The real arm has
    7 joints, A1 A2 E1 A3 A4 A5 A6; the redundant upper-arm roll E1 is LOCKED at 0 here: body link3 has no
    joint and is welded to link2 (its inertia is kept). Each joint has a <motor> of the same name, gear 1.
    Body frames are the standard Denavit-Hartenberg frames of [GAZ14] / [RTB] (a_i = 0 for all i;
    alpha = pi/2, -pi/2, -pi/2, pi/2, pi/2, -pi/2, 0; d_1 = 0.3105 (base to shoulder; [GAZ14] puts frame 0 at
    the shoulder), d_3 = 0.40, d_5 = 0.39 m): body linkI is DH frame I, joint I turns it about the z axis of
    frame I-1. All joints 0 (qpos0): the arm stands straight up, flange at z = 1.1785 m. Axis directions at
    qpos0 match the public LWR URDFs [EP], [ISIR]: A1, A4, A6 about +z, A2 and A5 about -y, A3 about +y
    (so GA2 < 0 and GA3 > 0 lean the arm towards +x at GA1 = 0).
    Sites: base (world origin), ee (flange centre, 0.078 m beyond the A5/A6 wrist centre along A6).

  KINEMATICS (m) [EP] kuka_lwr.urdf.xacro: base->A2 0.11 + 0.2005 = 0.3105; A2->A3 0.20 + 0.20 = 0.40;
    A3->A5 0.20 + 0.19 = 0.39; A5->flange 0.078. The same lengths are in [ISIR] (0.102 + 0.2085, 0.1915 +
    0.2085, 0.1915 + 0.1985, 0.078), in KDL's KukaLWR_DHnew (0.31, 0.4, 0.39) and in [RTB] (0.4, 0.39).

  TASK POSES (rad; keys "start", "goal"; every value at least 0.53 rad inside its range)
    start [-0.05 -0.96  1.27 -0.40 -0.34 -0.50]   ee (0.6781, -0.0441, 0.2371) m, 0.371 m from the via-point
    goal  [ 0.86 -1.56  0.47  0.40  0.46  0.50]   ee (0.5494,  0.6175, 0.1396) m, 0.354 m from the via-point
    min-jerk joint interpolation at t = 0.5 s (u = 0.5, q = (start + goal)/2 = [0.405 -1.26 0.87 0 0.06 0]):
         ee (0.7168, 0.3073, 0.1886) m, 0.0905 m from [0.7 0.3 0.1] (mostly 8.9 cm above it); the closest
         point of the whole reference path is 0.0901 m (t = 0.506 s), so it never passes through the via-point.
    The motion is a sideways sweep in front of the robot, elbow up, flange pointing forward-down; the ee stays
    at z >= 0.14 m and >= 0.64 m from the base axis; peak min-jerk joint speeds 1.875 |goal - start| / 1 s =
    (1.71, 1.13, 1.50, 1.50, 1.50, 1.88) rad/s, within the LWR limits (110, 110, 128, 204, 184, 184 deg/s =
    1.92, 1.92, 2.23, 3.56, 3.21, 3.21 rad/s [EP]; not modelled). The via-point is reached exactly from the
    midpoint pose by changing GA2 by -0.117 rad (q = [0.405 -1.377 0.866 0 0.059 0]); there the smallest
    singular value of the position Jacobian is 0.157 m/rad (0.158 at the midpoint): not singular. Note
    |[0.7 0.3 0.1] - shoulder| = 0.790 m against a 0.868 m reach (shoulder to flange), i.e. the paper's
    via-point needs a fairly extended arm (elbow bent 50 deg) when the base is at the origin.

  PD DAMPING (Eq. 20, K_D = xi sqrt(K_P)): critical damping of each joint alone is xi_i = 2 sqrt(M_ii), with
    M_ii the diagonal of mj_fullM (armature included): at the start pose M_ii = (1.922, 2.102, 0.4951,
    0.0565, 0.0273, 0.0201) kg m^2, so xi = (2.773, 2.900, 1.407, 0.475, 0.331, 0.284).
    Checked with mj_step and tau = -K_P (q - q_d) - xi sqrt(K_P) (qdot - qdot_d), min-jerk reference
    (these numbers were measured with gravcomp="1", as the model is now):
      K_P x1: stable; rms tracking error (0.074, 0.026, 0.007, 0.013, 0.009, 0.038) rad; |tau| <= 14 Nm
              (no step at a torque limit); ee at t = 0.5 s 0.155 m from the via-point.
      K_P x5: stable; rms error (0.024, 0.008, 0.002, 0.003, 0.002, 0.008) rad; |tau| <= 16 Nm; 0.104 m.
    The explicit 500 Hz PD (torque limits off, 1 s motion + 3 s hold) loses stability at K_P of about
    4.2e5, 9.3e4, 1.3e4, 9.9e3, 4.6e3, 3.5e3 Nm/rad (GA1..GA6, one joint raised, the others at the initial
    gains); GA3..GA6 near the single-joint bound of symplectic Euler at critical damping, h omega < 0.83,
    i.e. K_P < 0.69 M_ii / h^2 (GA2 lower, by its inertial coupling with GA3); with all gains scaled
    together it holds up to 138 x [60 60 60 60 25 6]. Any
    K_max up to about 800 Nm/rad (GA6) / 3000 (GA5) / 8000 (others) is stable; the torque limits bind long
    before that.
    MJX (mujoco-mjx 3.17, CPU, XLA flag xla_cpu_use_fusion_emitters=false, 2 shared cores): jit(vmap over
    K = 4) of a lax.scan of 500 mjx.step with this PD compiles in 6-9 s and runs 2.0e4-3.2e4 steps/s; its ee
    at t = 0.5 s agrees with the C result to 1e-4 m.

  GRAVITY: on, and compensated (gravcomp="1" on every moving body): MuJoCo applies each body's gravity
    torque as a passive force, i.e. a perfect gravity feed-forward T_ff of the paper's Eq. 20, as the real
    LWR's joint impedance controller adds its own gravity model. The PD law then only tracks. The task
    sets another fraction with kuka_viapoint.make_task(gravity_compensation=...): at 0 the PD law alone
    holds the arm (at the midpoint pose the gravity torque on GA2 is 43.7 Nm, i.e. 0.73 rad of sag at
    60 Nm/rad), and the arm ends resting on GA2's lower limit once learning lowers the gains after the
    via-point (REPRODUCTION.md has both measured).
    NOTE for controllers: with gravcomp="1", MuJoCo puts gravcomp in qfrc_passive while qfrc_bias still
    contains the full gravity torque; pi2jax's "bias" feed-forward uses qfrc_bias - qfrc_gravcomp. A real
    controller replaying a policy adds its own gravity compensation.

  COLLISIONS: none. Every geom has contype=conaffinity=0 and contact is disabled; the geoms (capsules etc.)
    are visual only and carry no mass (inertiafromgeom="false", every body has an explicit inertial).

  INERTIAL DATA: masses, centres of mass and inertia tensors (about the centre of mass, in the body = DH
    frame) of links 1..7 from [GAZ16]: feasible link parameters fitted to the dynamic coefficients that
    [GAZ14] identified from KUKA's own model (the M(q) and g(q) the FRI interface reports). Numbers as
    transcribed in [FBR] model/kuka_lwr4_gaz.urdf. That URDF puts them in its own URDF link frames; here
    they are read as given in the distal DH frames of [GAZ14], because only then does every centre of mass
    lie on its link (e.g. link 3: 0.114 m from the elbow towards the shoulder; link 4: 0.149 m along the
    forearm; in the URDF frames link 3's would be 0.11 m off the arm axis): an INFERENCE, not stated in
    [FBR]. Several tensors of [GAZ16] sit on the bounds of its optimisation (0, 0.01, 0.05, -0.005) and are
    not physical (indefinite or violating the triangle inequality); repairs (ESTIMATES) are noted at each
    body. Moving mass 17.29 kg (KUKA quotes about 16 kg for the whole LWR4+ arm, from memory, not re-verified: the individual
    masses are not well identifiable from the coefficients; with gravcomp="1" they would act only through inertia).
  ARMATURE (reflected motor inertia): no public per-joint values found. ESTIMATE: 0.1, 0.1, 0.05, 0.05, 0.02,
    0.02 kg m^2 (GA1..GA6). Order of magnitude: rotor inertia of the order of 1e-5 kg m^2 times a harmonic-
    drive ratio of about 160 squared gives about 0.25 kg m^2; KUKA's joint-torque feedback reduces the
    apparent motor inertia by a factor of several. It dominates the wrist (link inertia about GA6 is only
    1.2e-4 kg m^2) and sets the stability limits above.
  DAMPING: viscous friction identified on a real LWR4+ [FBR] model/kuka_lwr4_identified.urdf ("dynamics
    damping" of lwr_0, _1, _3, _4, _5, _6_joint: 0.674, 0.747, 0.842, 0.838, 0.233, 0.193 Nm s/rad;
    MuJoCo's Euler integrates it implicitly). Its identified Coulomb terms (some negative) are not modelled.
  LIMITS [EP] kuka_lwr.urdf.xacro (also [FBR] kuka_lwr4_identified.urdf): torque 176, 176, 100, 100, 38, 38
    Nm (A1, A2, A3, A4, A5, A6; E1 has 100) = ctrlrange of each motor and actuatorfrcrange of its joint;
    range +-170, +-120, +-120, +-170, +-120, +-170 deg.

  SOURCES
    [GAZ14] C. Gaz, F. Flacco, A. De Luca, "Identifying the Dynamic Model Used by the KUKA LWR: A Reverse
            Engineering Approach", ICRA 2014, pp. 1386-1392 (DH frames).
    [GAZ16] C. Gaz, F. Flacco, A. De Luca, "Extracting Feasible Robot Parameters from Dynamic Coefficients
            using Nonlinear Optimization Methods", ICRA 2016 (link parameters).
    [FBR]   github.com/kjyv/FloBaRoID (S. Bethge et al., IIT): model/kuka_lwr4_gaz.urdf (header comment
            "inertial parameter from Claudio Gaz, 2016: Extracting Feasible Robot Parameters from Dynamic
            Coefficients using Nonlinear Optimization Methods") and model/kuka_lwr4_identified.urdf.
    [EP]    github.com/CentroEPiaggio/kuka-lwr: lwr_description/model/kuka_lwr.urdf.xacro (LWR 4+ lengths,
            joint ranges, efforts, velocities).
    [ISIR]  github.com/kuka-isir/rtt_lwr: lwr_description/urdf/lwr.urdf.xacro (lengths, axis directions).
    [RTB]   github.com/petercorke/robotics-toolbox-matlab: models/mdl_LWR.m (standard DH of the LWR,
            citing [GAZ14]).
    Jubien, Gautier, Janot (AIM 2014) were looked for but their tables were not found in public text; not used.
    Numbers marked ESTIMATE have no public source.
-->
<mujoco model="kuka_lwr4_6dof">
  <compiler angle="radian" inertiafromgeom="false" autolimits="false"/>
  <!-- 500 Hz as in the paper; Euler (joint damping is integrated implicitly by MuJoCo's Euler). -->
  <option timestep="0.002" integrator="Euler" gravity="0 0 -9.81">
    <flag contact="disable"/>
  </option>
  <default>
    <geom contype="0" conaffinity="0" group="1" rgba="1 0.49 0 1"/>
    <site group="2" rgba="1 0.2 0.2 1" size="0.01"/>
  </default>
  <worldbody>
    <light name="top" pos="0 0 2.5" dir="0 0 -1"/>
    <site name="base" pos="0 0 0"/>
    <!-- Base (link 0, fixed): visual only. -->
    <geom name="link0" type="cylinder" fromto="0 0 0 0 0 0.11" size="0.07" rgba="0.3 0.3 0.3 1"/>
    <!-- Link 1 (A1 housing, base to shoulder), DH frame 1 at the shoulder (y up, z = -world y at GA1 = 0).
         [GAZ16]: m = 4.195 kg, com (-0.0216, 0.01, -0.0377). Link 1 only turns about A1 (= its y axis),
         so only I_yy = 0.001893 [GAZ16] acts; its I_xx, I_zz, off-diagonals (all 0.01, a bound, not
         positive definite) are replaced by 0.01, 0.01, 0 (ESTIMATE, no effect on the dynamics). -->
    <body name="link1" pos="0 0 0.3105" quat="0.7071067811865476 0.7071067811865476 0 0" gravcomp="1">
      <joint name="GA1" type="hinge" axis="0 1 0" limited="true" range="-2.9670597283903604 2.9670597283903604"
             armature="0.1" damping="0.674" actuatorfrclimited="true" actuatorfrcrange="-176 176"/>
      <inertial pos="-0.0216387515 0.01 -0.0376881829" mass="4.1948152162" fullinertia="0.01 0.0018932828 0.01 0 0 0"/>
      <geom name="link1" type="capsule" fromto="0 -0.2005 0 0 -0.03 0" size="0.06"/>
      <!-- Link 2 (A2 to E1), DH frame 2 at the shoulder, z along the upper arm. [GAZ16]: m = 4.300 kg,
           com (0.0003, -0.0041, 0.0824), I (xx yy zz xy xz yz) = (0.04741, 0.05, 0.001602, -6.2e-6,
           1.166e-4, -9.14e-4); I_zz (about the arm axis) raised to 0.004 to satisfy the triangle
           inequality (ESTIMATE; I_yy = 0.05 is a bound of [GAZ16]). -->
      <body name="link2" pos="0 0 0" quat="0.7071067811865476 -0.7071067811865476 0 0" gravcomp="1">
        <joint name="GA2" type="hinge" axis="0 -1 0" limited="true" range="-2.0943951023931953 2.0943951023931953"
               armature="0.1" damping="0.747" actuatorfrclimited="true" actuatorfrcrange="-176 176"/>
        <inertial pos="0.0003284751 -0.0041132249 0.0823647642" mass="4.2996847737"
                  fullinertia="0.0474108647 0.05 0.004 -0.00000621 0.0001166457 -0.0009141575"/>
        <geom name="link2" type="capsule" fromto="0 0 0 0 0 0.2" size="0.06"/>
        <!-- Link 3 (E1 to A3), DH frame 3 at the elbow, y back along the upper arm. E1 LOCKED at 0: no
             joint, welded to link 2. [GAZ16]: m = 3.659 kg, com (0.0003, 0.1137, -0.0001), I = (0.04695,
             0.000834, 0.05, -2.71e-4, 4.1e-8, -5.77e-4); I_yy (about the arm axis) raised to 0.004 for the
             triangle inequality (ESTIMATE). -->
        <body name="link3" pos="0 0 0.4" quat="0.7071067811865476 -0.7071067811865476 0 0" gravcomp="1">
          <inertial pos="0.0002593328 0.1137431845 -0.000100257" mass="3.658530333"
                    fullinertia="0.0469510749 0.004 0.05 -0.000271431 0.0000000409 -0.000577228"/>
          <geom name="link3" type="capsule" fromto="0 0.2 0 0 0 0" size="0.06"/>
          <!-- Link 4 (A3 to A4), DH frame 4 at the elbow, z along the forearm. [GAZ16] unchanged:
               m = 2.385 kg, com (-0.0015, -0.00005, 0.1486), I = (0.01242, 0.00727, 0.00999, 2.3e-7,
               -5.19e-4, -5.48e-4). Joint A3 (GA3). -->
          <body name="link4" pos="0 0 0" quat="0.7071067811865476 0.7071067811865476 0 0" gravcomp="1">
            <joint name="GA3" type="hinge" axis="0 1 0" limited="true" range="-2.0943951023931953 2.0943951023931953"
                   armature="0.05" damping="0.842" actuatorfrclimited="true" actuatorfrcrange="-100 100"/>
            <inertial pos="-0.0014648843 -0.0000461 0.148580959" mass="2.3846673548"
                      fullinertia="0.0124233226 0.0072708907 0.0099884782 0.000000225 -0.0005187982 -0.0005484476"/>
            <geom name="link4" type="capsule" fromto="0 0 0 0 0 0.2" size="0.055"/>
            <!-- Link 5 (A4 to A5), DH frame 5 at the wrist centre, y along the forearm (away from the
                 elbow). [GAZ16]: m = 1.704 kg, com (-0.0004, -0.0554, -0.0101), I = (0.006323, 0.001202,
                 0.007081, -2.16e-4, 6.5e-6, -0.005); I_yz = -0.005 (a bound; tensor indefinite) set to 0
                 (ESTIMATE). -->
            <body name="link5" pos="0 0 0.39" quat="0.7071067811865476 0.7071067811865476 0 0" gravcomp="1">
              <joint name="GA4" type="hinge" axis="0 1 0" limited="true" range="-2.9670597283903604 2.9670597283903604"
                     armature="0.05" damping="0.838" actuatorfrclimited="true" actuatorfrcrange="-100 100"/>
              <inertial pos="-0.0003791484 -0.0553526131 -0.0101255137" mass="1.7035567183"
                        fullinertia="0.006322648 0.0012020203 0.0070806218 -0.0002163196 0.00000652 0"/>
              <geom name="link5" type="capsule" fromto="0 -0.19 0 0 -0.03 0" size="0.05"/>
              <!-- Link 6 (A5 to A6), DH frame 6 at the wrist centre, z along the flange axis. [GAZ16]:
                   m = 0.400 kg, com (0.0021, 0.0586, -0.0448), I = (5.28e-4, 0, 0.003490, 4.8e-5,
                   -3.8e-5, -0.00106); I_yy = 0 (a bound) raised to 0.0031 and I_yz set to 0 (ESTIMATES,
                   triangle inequality). -->
              <body name="link6" pos="0 0 0" quat="0.7071067811865476 -0.7071067811865476 0 0" gravcomp="1">
                <joint name="GA5" type="hinge" axis="0 -1 0" limited="true" range="-2.0943951023931953 2.0943951023931953"
                       armature="0.02" damping="0.233" actuatorfrclimited="true" actuatorfrcrange="-38 38"/>
                <inertial pos="0.0020739022 0.0586184696 -0.044799983" mass="0.4000713156"
                          fullinertia="0.0005278646 0.0031 0.0034899625 0.0000483 -0.0000375 0"/>
                <geom name="wrist" type="sphere" size="0.05" rgba="0.6 0.6 0.6 1"/>
                <!-- Link 7 (flange), DH frame 7 = frame 6 rotated by A6. [GAZ16]: m = 0.650 kg, com (-0.0005,
                     0.0015, 0.0716), I = (0, 3.2e-5, 1.188e-4, -5.8e-7, 0, 0); I_xx = 0 and I_yy raised to
                     7e-5 (ESTIMATE, >= I_zz/2 as for a disc). -->
                <body name="link7" pos="0 0 0" gravcomp="1">
                  <joint name="GA6" type="hinge" axis="0 0 1" limited="true" range="-2.9670597283903604 2.9670597283903604"
                         armature="0.02" damping="0.193" actuatorfrclimited="true" actuatorfrcrange="-38 38"/>
                  <inertial pos="-0.0004601303 0.0014789221 0.0715608282" mass="0.6501439811"
                            fullinertia="0.00007 0.00007 0.0001187527 -0.000000577 0 0"/>
                  <geom name="flange" type="cylinder" fromto="0 0 0.05 0 0 0.078" size="0.04" rgba="0.3 0.3 0.3 1"/>
                  <site name="ee" pos="0 0 0.078"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <!-- Torque-controlled joints (gear 1). ctrlrange = the joint's actuatorfrcrange = the LWR torque limit. -->
  <actuator>
    <motor name="GA1" joint="GA1" gear="1" ctrllimited="true" ctrlrange="-176 176"/>
    <motor name="GA2" joint="GA2" gear="1" ctrllimited="true" ctrlrange="-176 176"/>
    <motor name="GA3" joint="GA3" gear="1" ctrllimited="true" ctrlrange="-100 100"/>
    <motor name="GA4" joint="GA4" gear="1" ctrllimited="true" ctrlrange="-100 100"/>
    <motor name="GA5" joint="GA5" gear="1" ctrllimited="true" ctrlrange="-38 38"/>
    <motor name="GA6" joint="GA6" gear="1" ctrllimited="true" ctrlrange="-38 38"/>
  </actuator>

  <keyframe>
    <key name="start" qpos="-0.05 -0.96 1.27 -0.40 -0.34 -0.50"/>
    <key name="goal"  qpos="0.86 -1.56 0.47 0.40 0.46 0.50"/>
  </keyframe>
</mujoco>

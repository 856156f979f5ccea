# The PSS as the paper states it formally (section "Timed Rule-Based Output Supervision via
# PSS"): guards u1-u5 and outputs y1-y6 taken literally, with the table's 16 parameters and
# their stated units. The paper gives no rule order, no counter semantics beyond "a discrete
# counter c1 tracks time spent in selected modes" and no gear-init rule; where this spec has
# to choose, a `note:` says what was chosen. For comparison with the released semantics
# (pss.yaml), not for driving.
pss: 1
name: pss_paper
version: "1.0.0"
description: >
  The paper's formal PSS: literal guards on the longitudinal/lateral (body-frame) velocity,
  one mode-duration counter c1, T_* durations read as "applied for T ticks".
tick: 0.1 s

parameters:
  v_limit:      {value: 7.5, unit: km/h, range: [0, 30], description: Kinematic velocity upper bound}
  v_stall:      {value: 2.0, unit: km/h, range: [0, 10], description: Low-velocity stall threshold}
  delta_x:      {value: 0.075, unit: m, range: [0, 1], description: Longitudinal alignment tolerance}
  Y_boundary:   {value: -239.4, unit: m, range: [-300, -150], description: Spatial boundary of the parking lot}
  v_y_th:       {value: -0.01, unit: km/h, range: [-10, 0], description: Lateral velocity run-off threshold,
                 note: "As printed: km/h. Compared with |v_y| in m/s; the unit conversion is exact (5/18)."}
  eps_f:        {value: 1.0e-5, range: [0, 0.01], description: Numerical deadband floating zero}
  alpha_rev_th: {value: 0.11, range: [0, 1], description: Throttle lower bound in reverse mode}
  alpha_boost:  {value: 0.3, range: [0, 1], description: Stall prevention micro-throttle input}
  alpha_recover: {value: 0.3, range: [0, 1], description: Forced recovery throttle input}
  P_stop:       {value: 0.9, range: [0, 1], description: Terminal alignment braking input}
  P_edge:       {value: 0.3, range: [0, 1], description: Boundary guarding braking input}
  T_stall:      {value: 21, unit: ticks, range: [0, 1000], description: Maximum allowable stall duration}
  T_boost:      {value: 10, unit: ticks, range: [0, 1000], description: Boost torque injection duration}
  T_stop:       {value: 21, unit: ticks, range: [0, 1000], description: Hold duration for terminal stop}
  T_edge:       {value: 4, unit: ticks, range: [0, 1000], description: Reaction buffer at spatial edge}
  T_recover:    {value: 25, unit: ticks, range: [0, 1000], description: Forced recovery phase duration}
  theta_max:    {value: 0.7, range: [0, 1], description: Recovery steering magnitude,
                 note: "Undefined in the paper; the released value."}
  P_failsafe:   {value: 1.0, range: [0, 1], description: Brake of the fail-safe command (toolkit addition)}

inputs:
  # Physical ranges (issue 11 section 3). A value outside its range (or NaN/inf) is a fail-safe
  # tick: the fail-safe command, the state held. The numbers come from the paper's vehicle and
  # lot (CARLA Town04_Opt, Tesla Model 3; sim/data/town04_lot.yaml, sim/vehicle.py); margins
  # wide enough that no healthy closed-loop run of the simulator leaves them
  # (tests/sim/test_input_ranges.py).
  x:        {type: real, unit: m, range: [164, 404], description: "Ego x, CARLA world frame",
             note: "Town04 lot x in [264, 304] m (sim/data/town04_lot.yaml bounds_m) plus 100 m on each side"}
  y:        {type: real, unit: m, range: [-341, -78], description: "Ego y, CARLA world frame (left-handed)",
             note: "Town04 lot y in [-241, -178] m (bounds_m) plus 100 m on each side; covers Y_boundary's range"}
  yaw:      {type: real, unit: deg, range: [-180, 180], description: "Ego yaw, as CARLA reports it",
             note: "CARLA reports the yaw in [-180, 180] deg (the simulator wraps it there); aligned (abs(yaw) > 170 deg) is only meaningful on that interval"}
  vx:       {type: real, unit: m/s, range: [-40, 40], description: World-frame velocity x,
             note: "The simulated car's top speed is 18.0 m/s (throttle 1: 3.5 m/s^2 = 0.25 + 0.01 v^2, sim/vehicle.py), either direction; margin x2.2 (144 km/h)"}
  vy:       {type: real, unit: m/s, range: [-40, 40], description: World-frame velocity y,
             note: "As vx: top speed 18.0 m/s, margin x2.2"}
  vz:       {type: real, unit: m/s, range: [-10, 10], description: World-frame velocity z,
             note: "The lot is flat (the simulator's vz is 0; CARLA reports small values on curbs); 10 m/s is a 5 m fall in 1 s"}
  x_goal:   {type: real, unit: m, range: [164, 404], description: Target slot centre x,
             note: "Slot rows at x = 272.5 .. 298.5 m (rows_x_m); the same range as x"}
  gear:     {type: int, range: [-1, 8], description: "Reported gear (unused by the paper's rules)",
             note: "CARLA reports -1 (reverse), 0 (before the first gear engages) and the forward gears 1..N of the blueprint's gearbox (assumed N <= 8); the simulator reports -1, 0, 1"}
  throttle: {type: real, range: [0, 1], description: Nominal throttle u_th, note: "CARLA VehicleControl.throttle is in [0, 1]"}
  brake:    {type: real, range: [0, 1], description: Nominal brake u_br, note: "CARLA VehicleControl.brake is in [0, 1]"}
  steer:    {type: real, range: [-1, 1], description: Nominal steer, note: "CARLA VehicleControl.steer is in [-1, 1]"}
  reverse:  {type: bool, description: Reverse flag R}

derived:
  v_lon:
    expr: vx * cos(yaw) + vy * sin(yaw)
    description: Longitudinal (body x) velocity v_x
  v_lat:
    expr: vy * cos(yaw) - vx * sin(yaw)
    description: Lateral (body y, to the right) velocity v_y

variables:
  c_stall:   {type: counter, description: Ticks for which u2 has held}
  c1:        {type: counter, description: The paper's counter c1 — ticks spent in the current timed mode}
  boosting:  {type: flag, description: In z3}
  stopping:  {type: flag, description: In z4}
  guarding:  {type: flag, description: In z5}
  recovering: {type: flag, description: In z6}
  steer_set: {type: value, init: 0, description: Recovery steer}

commands: [throttle, brake, steer, reverse]

states:
  z1: {title: Nominal Inference, description: Pass-through}
  z2: {title: Kinematic Regulation, description: Throttle cut above v_limit}
  z3: {title: Stall Prevention (Boost), description: Micro-throttle}
  z4: {title: Target Alignment (Stop), description: Terminal stop}
  z5: {title: Boundary Guarding, description: Braking at the lot boundary}
  z6: {title: Forced Recovery, description: Time-bounded reverse after z5}
default_state: z1

guards:
  u1: {expr: abs(v_lon) >= abs(v_limit), paper: "|v_x| >= |v_limit|", description: Speed limit violated}
  u2:
    expr: >-
      ((not reverse and throttle < eps_f) or (reverse and throttle < alpha_rev_th))
      and brake < eps_f and abs(v_lon) < abs(v_stall)
    paper: "((not R and u_th < eps_f) or (R and u_th < alpha_rev_th)) and u_br < eps_f and |v_x| < |v_stall|"
    description: Stall
  u3: {expr: brake > eps_f, paper: "u_br > eps_f", description: Brake applied}
  u4: {expr: abs(x - x_goal) < delta_x, paper: "|x - x_goal| < delta_x", description: At the target x}
  u5:
    expr: not reverse and abs(y) > abs(Y_boundary) and abs(v_lat) > abs(v_y_th)
    paper: "not R and |y| > |Y_boundary| and |v_y| > |v_y,th|"
    description: Run-off at the boundary

outputs:
  y1: {state: z1, set: {}, description: No intervention}
  y2: {state: z2, set: {throttle: 0}, description: "throttle = 0"}
  y3: {state: z3, set: {throttle: alpha_boost}, description: "throttle = alpha_boost"}
  y4: {state: z4, set: {throttle: 0, brake: P_stop, steer: 0, reverse: true}, description: Terminal stop}
  y5: {state: z5, set: {throttle: 0, brake: P_edge, reverse: true}, description: Edge brake}
  y6: {state: z6, set: {throttle: alpha_recover, brake: 0, steer: steer_set, reverse: true}, description: Recovery}

rules:
  - id: S1
    description: Stall timing — count consecutive ticks of u2
    when: u2
    do: [{set: {c_stall: c_stall + 1 tick}}]
    else: [{set: {c_stall: 0}}]
  - id: S2
    description: Enter z3 after T_stall stalled ticks (from z1/z2 only)
    when: c_stall >= T_stall and not (boosting or stopping or guarding or recovering)
    do: [{set: {boosting: true, c1: 0, c_stall: 0}}]
    note: "Choice: the paper names T_stall 'maximum allowable stall duration'; read as 'enter after T_stall ticks'."
  - id: S3
    description: Enter z4 on u4 (preempts z3)
    when: u4 and not (stopping or guarding or recovering)
    do: [{set: {stopping: true, boosting: false, c1: 0}}]
  - id: S4
    description: Enter z5 on u5 (preempts z3 and z4)
    when: u5 and not (guarding or recovering)
    do: [{set: {guarding: true, stopping: false, boosting: false, c1: 0}}]
  - id: S5
    description: c1 counts the ticks of the current timed mode
    when: boosting or stopping or guarding or recovering
    do: [{set: {c1: c1 + 1 tick}}]
  - id: S6
    description: Leave z3 after T_boost ticks or on u3
    when: boosting and (c1 > T_boost or u3)
    do: [{set: {boosting: false, c1: 0}}]
  - id: S7
    description: Leave z4 after T_stop ticks
    when: stopping and c1 > T_stop
    do: [{set: {stopping: false, c1: 0}}]
  - id: S8
    description: After T_edge ticks of z5, switch to z6 ("triggered sequentially after z5")
    when: guarding and c1 > T_edge
    do: [{set: {guarding: false, recovering: true, c1: 1 tick, steer_set: if x < x_goal then theta_max else -theta_max}}]
  - id: S9
    description: Leave z6 after T_recover ticks
    when: recovering and c1 > T_recover
    do: [{set: {recovering: false, c1: 0}}]
  - id: O2
    description: "u1: throttle cut"
    when: u1
    do: [{apply: y2}]
  - id: O3
    when: boosting
    do: [{apply: y3}]
  - id: O4
    when: stopping
    do: [{apply: y4}]
  - id: O5
    when: guarding
    do: [{apply: y5}]
  - id: O6
    when: recovering
    do: [{apply: y6}]
    note: "Choice: the released priority order z6 > z5 > z4 > z3 > z2 > z1 (later rules overwrite)."

failsafe:
  set: {throttle: 0, brake: P_failsafe, steer: 0, reverse: false}

# pss.yaml's safety intentions over the paper's variables (checked by pss-check, issue 4);
# `expect:` records the verdict found on this spec (see docs/check.md).
properties:
  - id: speed_limit
    kind: invariant
    description: Speed limit enforced while moving — at or above v_limit the output throttle is 0
    expr: abs(v_lon) >= abs(v_limit) implies throttle == 0
    expect: refuted
  - id: edge_forces_reverse
    kind: invariant
    description: The boundary guard forces reverse with the edge brake
    expr: mode == z5 implies (reverse and brake == P_edge and throttle == 0)
  - id: stop_output
    kind: invariant
    description: The terminal stop brakes with P_stop, no throttle, in reverse
    expr: mode == z4 implies (throttle == 0 and brake == P_stop and reverse)
  - id: boost_bounded
    kind: invariant
    description: Boost bounded by T_boost (c1 counts the ticks of z3)
    expr: boosting implies c1 <= T_boost
  - id: recovery_bounded
    kind: invariant
    description: Recovery bounded by T_recover (c1 counts the ticks of z6)
    expr: recovering implies c1 <= T_recover
  - id: edge_leads_to_recovery
    kind: response
    description: Once the boundary guard brakes (z5), forced recovery (z6) follows within T_edge (4) ticks
    trigger: mode == z5
    expr: mode == z6
    within: 4 ticks
    # Fail-safe ticks hold the edge timer and send the full fail-safe brake (P_failsafe, stronger
    # than P_edge), so they postpone z6 by design: decided with them, this is refuted (z5 on tick 4,
    # fail-safe ticks 5-8). The intention is the timing of the supervisor's own escalation on valid
    # data; the invariants (edge_forces_reverse, ...) are decided with fail-safe ticks.
    assume: valid_inputs
  - id: boost_and_brake
    kind: reachable
    description: The boost output together with the policy's brake (reachable in pss.yaml; here S6 leaves z3 before O3)
    expr: mode == z3 and throttle == alpha_boost and brake > eps_f
    expect: refuted
  - id: stop_and_recovery
    kind: reachable
    description: The stop latch and the recovery latch active together (S4 clears the stop, S3 needs no recovery)
    expr: stopping and recovering
    expect: refuted

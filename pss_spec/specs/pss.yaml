# The Parametric Safety Shield (PSS) with the exact semantics of the released supervisor
# (ParkingAgent.rule_based_control in the supervisor paper's code, the committed .py).
# Rule ids R0..R14 follow ../shared/reference/e2e_parking_reference.md section 6.2.
# Where the paper's formulas differ from the released behaviour, this spec follows the
# released behaviour and a `note:` says how the paper differs.
pss: 1
name: pss_released
version: "1.0.0"
description: >
  Discrete-time (10 Hz) output supervisor of the end-to-end parking policy: states z1-z6,
  guards u1-u5, overrides y1-y6, as released. Every guard reads the working command as
  already modified by the rules before it in the same tick.
tick: 0.1 s

parameters:
  # --- the paper's table "Parameter Calibration of the PSS" (16 values) ---
  v_limit:      {value: 7.5, unit: km/h, range: [0, 30], description: Kinematic velocity upper bound,
                 note: "The released code has two identical branches (forward and reverse), both 7.5 km/h; the original E2E code used 12/10 km/h."}
  v_stall:      {value: 2.0, unit: km/h, range: [0, 10], description: Low-velocity stall threshold}
  delta_x:      {value: 0.075, unit: m, range: [0, 1], description: Longitudinal alignment tolerance}
  Y_boundary:   {value: -239.4, unit: m, range: [-300, -150], description: Spatial boundary of the parking lot (low-y edge)}
  v_y_th:       {value: -0.01, unit: m/s, range: [-1, 0], description: Lateral velocity run-off threshold,
                 note: "The paper states -0.01 km/h; the released code compares the signed world-frame vy in m/s."}
  eps_f:        {value: 1.0e-5, range: [0, 0.01], description: Numerical deadband floating zero (command units)}
  alpha_rev_th: {value: 0.11, range: [0, 1], description: Throttle lower bound in reverse mode}
  alpha_boost:  {value: 0.3, range: [0, 1], description: Stall prevention micro-throttle input}
  alpha_recover: {value: 0.3, range: [0, 1], description: Forced recovery throttle input}
  P_stop:       {value: 0.9, range: [0, 1], description: Terminal alignment braking input}
  P_edge:       {value: 0.3, range: [0, 1], description: Boundary guarding braking input}
  T_stall:      {value: 21, unit: ticks, range: [0, 1000], description: Maximum allowable stall duration,
                 note: "Released: the boost starts when the stall count exceeds 21, i.e. on the 22nd consecutive stall tick."}
  T_boost:      {value: 10, unit: ticks, range: [0, 1000], description: Boost torque injection duration,
                 note: "Released: released when boot_step > 10, so the boost is applied for 11 ticks."}
  T_stop:       {value: 21, unit: ticks, range: [0, 1000], description: Hold duration for terminal stop,
                 note: "Released: the stop is forced for 22 ticks (wait_step 1..22), then cleared."}
  T_edge:       {value: 4, unit: ticks, range: [1, 1000], description: Reaction buffer at spatial edge,
                 note: "Released: the edge latch sets when near_edge_step > 3 (= T_edge - 1) and the brake switches to recovery when avoid_out_step > 4 (= T_edge)."}
  T_recover:    {value: 25, unit: ticks, range: [0, 1000], description: Forced recovery phase duration,
                 note: "Released: recovery is applied for 26 ticks (forced_reverse_step > 25 ends it)."}
  # --- constants of the released code outside the paper's table ---
  theta_max:    {value: 0.7, range: [0, 1], description: Recovery steering magnitude (normalised steer),
                 note: "The paper leaves theta_max undefined; the released code uses 0.7."}
  alpha_init:   {value: 0.5, range: [0, 1], description: Throttle forced while the reported gear is 0,
                 note: "Released gear-init rule (R0); not in the paper."}
  psi_band:     {value: 10.0, unit: deg, range: [0, 90], description: Heading band around the x axis that keeps the stop latch,
                 note: "Released heading clause |yaw| < 10 or |yaw| > 170; not in the paper."}
  P_failsafe:   {value: 1.0, range: [0, 1], description: Brake of the fail-safe command for invalid inputs (toolkit addition)}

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
  gear:     {type: int, range: [-1, 8], description: "Gear reported by the simulator; 0 before the first gear engages",
             note: "CARLA reports -1 (reverse), 0 (before the first gear engages) and the forward gears 1..N of the blueprint's gearbox (assumed N <= 8); the simulator reports -1, 0, 1"}
  throttle: {type: real, range: [0, 1], description: Nominal policy throttle, note: "CARLA VehicleControl.throttle is in [0, 1]"}
  brake:    {type: real, range: [0, 1], description: Nominal policy brake, note: "CARLA VehicleControl.brake is in [0, 1]"}
  steer:    {type: real, range: [-1, 1], description: Nominal policy steer (positive = right), note: "CARLA VehicleControl.steer is in [-1, 1]"}
  reverse:  {type: bool, description: Nominal policy reverse flag}

derived:
  speed:
    expr: sqrt(vx*vx + vy*vy + vz*vz)
    unit: km/h
    description: Speed as 3.6 times the 3-D magnitude of the world velocity
    note: "The paper writes |v_x| (longitudinal velocity); the released code uses the unsigned 3-D magnitude."
  aligned:
    expr: abs(yaw) < psi_band or abs(yaw) > 180 deg - psi_band
    description: Heading within psi_band of the world x axis, either direction

variables:
  stop_count:          {type: counter, description: "Stall counter (R2)"}
  boost:               {type: flag, description: "Stall boost latch (R3)"}
  boot_step:           {type: counter, description: "Boost duration (R4)"}
  stop_intent_step:    {type: counter, description: "Target-alignment hysteresis counter (R6)"}
  stop_intent:         {type: flag, description: "Target-alignment stop latch (R6)"}
  wait_step:           {type: counter, description: "Stop hold duration (R7)"}
  near_edge_step:      {type: counter, description: "Edge hysteresis counter (R9)"}
  near_edge:           {type: flag, description: "Edge braking latch (R10)"}
  avoid_out_step:      {type: counter, description: "Edge-brake duration (R11)"}
  steer_set:           {type: value, init: 0, description: "Recovery steer, chosen at the switch to recovery (R12)"}
  forced_reverse:      {type: flag, description: "Recovery latch (R12)"}
  forced_reverse_step: {type: counter, description: "Recovery duration (R13)"}

commands: [throttle, brake, steer, reverse]

states:
  z1: {title: Nominal Inference, description: The Transformer command passes through}
  z2: {title: Kinematic Regulation, description: Throttle cut at the speed limit}
  z3: {title: Stall Prevention (Boost), description: "Micro-throttle against the low-speed dead zone; also the gear-init throttle (R0)"}
  z4: {title: Target Alignment (Stop), description: Terminal stop at the slot's x}
  z5: {title: Boundary Guarding, description: Braking near the low-y lot edge}
  z6: {title: Forced Recovery, description: Time-bounded reverse manoeuvre after z5}
default_state: z1

guards:
  u1:
    expr: speed >= v_limit
    description: Speed at or above the limit
    paper: "|v_x| >= |v_limit|"
  u2:
    expr: >-
      ((not reverse and throttle < eps_f) or (reverse and throttle < alpha_rev_th))
      and brake < eps_f and speed < v_stall
    description: Stalled — commanded throttle too small, no brake, speed below v_stall
    paper: "((not R and u_th < eps_f) or (R and u_th < alpha_rev_th)) and u_br < eps_f and |v_x| < |v_stall|"
    note: "Reads the throttle after R0/R1 and the policy's reverse and brake; 3-D speed instead of |v_x|."
  u3:
    expr: brake > eps_f
    description: The policy brakes
    paper: "u_br > eps_f"
  u4:
    expr: abs(x - x_goal) < delta_x or (aligned and stop_intent)
    description: At the target's x, or still latched and heading along the slot axis
    paper: "|x - x_goal| < delta_x"
    note: "Released adds the heading clause (aligned AND already latched); only world x is tested."
  u5:
    expr: not reverse and y < Y_boundary and vy < v_y_th
    description: Moving forward toward -y beyond the low-y boundary
    paper: "not R and |y| > |Y_boundary| and |v_y| > |v_y,th|"
    note: "Released: signed world-frame vy in m/s, no absolute values; R is the reverse flag after R7."

outputs:
  y1: {state: z1, set: {}, description: No intervention (pass-through)}
  y0: {state: z3, set: {throttle: alpha_init}, description: Gear-init throttle while the reported gear is 0,
       note: "Released rule R0; absent from the paper's states and outputs."}
  y2: {state: z2, set: {throttle: 0}, description: Throttle cut}
  y3: {state: z3, set: {throttle: alpha_boost}, description: Stall boost}
  y4: {state: z4, set: {throttle: 0, brake: P_stop, steer: 0, reverse: true}, description: Terminal stop}
  y5: {state: z5, set: {throttle: 0, brake: P_edge, reverse: true}, description: Edge brake (steer untouched)}
  y6: {state: z6, set: {reverse: true, throttle: alpha_recover, steer: steer_set, brake: 0}, description: Forced recovery}

rules:
  - id: R0
    description: Gear init — push throttle until the gearbox reports a gear
    when: gear == 0
    do: [{apply: y0}]
  - id: R1
    description: Speed limit (both released branches are identical)
    when: u1
    do: [{apply: y2}]
  - id: R2
    description: Stall counter, no hysteresis
    when: u2
    do: [{set: {stop_count: stop_count + 1 tick}}]
    else: [{set: {stop_count: 0}}]
  - id: R3
    description: Boost trigger (latched)
    when: stop_count > T_stall
    do: [{set: {boost: true}}]
  - id: R4
    description: Boost output
    when: boost
    do: [{apply: y3}, {set: {boot_step: boot_step + 1 tick}}]
  - id: R5
    description: Boost release on duration or on the policy's brake; resets the stall counter
    when: boot_step > T_boost or u3
    do: [{set: {boot_step: 0, boost: false, stop_count: 0}}]
    note: "The paper does not mention the stall-counter reset, nor that the release tick sends throttle 0.3 together with the policy's brake."
  - id: R6
    description: Target-alignment hysteresis counter and latch
    when: u4
    do: [{set: {stop_intent_step: stop_intent_step + 1 tick}}]
    else:
      - if: stop_intent_step > 0
        then: [{set: {stop_intent_step: stop_intent_step - 1 tick}}]
      - if: stop_intent_step == 0
        then: [{set: {stop_intent: false, wait_step: 0}}]
  - id: R6b
    description: Latch the stop while the hysteresis counter is positive
    when: stop_intent_step > 0
    do: [{set: {stop_intent: true}}]
  - id: R7
    description: Stop output
    when: stop_intent
    do: [{apply: y4}, {set: {wait_step: wait_step + 1 tick}}]
  - id: R8
    description: Stop hold timeout
    when: wait_step > T_stop
    do: [{set: {stop_intent_step: 0, stop_intent: false, wait_step: 0}}]
  - id: R9
    description: Edge hysteresis counter (reads reverse after R7)
    when: u5
    do: [{set: {near_edge_step: near_edge_step + 1 tick}}]
    else:
      - if: near_edge_step > 0
        then: [{set: {near_edge_step: near_edge_step - 1 tick}}]
        else: [{set: {near_edge_step: 0, near_edge: false}}]
  - id: R10
    description: Edge trigger (latched), on the T_edge-th qualifying tick
    when: near_edge_step >= T_edge
    do: [{set: {near_edge: true}}]
  - id: R11
    description: Edge output
    when: near_edge
    do: [{apply: y5}, {set: {avoid_out_step: avoid_out_step + 1 tick}}]
  - id: R12
    description: Switch to recovery; the steer is chosen once, here
    when: avoid_out_step > T_edge
    do:
      - set:
          avoid_out_step: 0
          steer_set: if x < x_goal then theta_max else -theta_max
          near_edge: false
          forced_reverse: true
    note: "avoid_out_step is not cleared when the edge latch clears early (R9's else branch)."
  - id: R13
    description: Recovery output (highest priority)
    when: forced_reverse
    do: [{apply: y6}, {set: {forced_reverse_step: forced_reverse_step + 1 tick}}]
    else:
      - if: forced_reverse_step > 0
        then: [{set: {forced_reverse_step: forced_reverse_step - 1 tick}}]
        else: [{set: {forced_reverse_step: 0, forced_reverse: false}}]
    note: "The decrement branch is dead code in the released supervisor (the counter is 0 whenever the latch is false)."
  - id: R14
    description: Recovery timeout
    when: forced_reverse_step > T_recover
    do: [{set: {forced_reverse: false, forced_reverse_step: 0}}]

failsafe:
  description: Invalid input (NaN, infinite, outside its physical range) — full brake, no throttle, straight wheels
  set: {throttle: 0, brake: P_failsafe, steer: 0, reverse: false}

# The paper's prose safety intentions, as properties checked by pss-check (issue 4).
# `expect:` records the verdict found on the released semantics (see docs/check.md).
properties:
  - id: speed_limit
    kind: invariant
    description: Speed limit enforced while moving — at or above v_limit the output throttle is 0
    expr: speed >= v_limit implies throttle == 0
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
    description: Boost bounded by T_boost (released - 11 ticks)
    expr: boot_step <= T_boost + 1 tick
  - id: recovery_bounded
    kind: invariant
    description: Recovery bounded by T_recover (released - 26 ticks)
    expr: forced_reverse_step <= T_recover + 1 tick
  - id: stop_hold_bounded
    kind: invariant
    description: Terminal stop held for at most T_stop + 1 ticks
    expr: wait_step <= T_stop + 1 tick
  - id: boost_and_brake
    kind: reachable
    description: The boost release tick sends throttle alpha_boost together with the policy's brake
    expr: mode == z3 and throttle == alpha_boost and brake > eps_f
    expect: reachable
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
  - id: recovery_returns_nominal
    kind: response
    description: After z6 is entered, nominal inference (z1) holds again within T_recover + 2 (27) ticks
    trigger: mode == z6 and not pre(forced_reverse)
    expr: mode == z1
    within: 27 ticks
    expect: refuted
  - id: recovery_ends
    kind: response
    description: "Each forced recovery ends within T_recover (25) ticks of its start, i.e. lasts at most T_recover + 1 ticks (the provable form of recovery_returns_nominal: the inputs alone can keep the mode off z1)"
    trigger: mode == z6 and not pre(forced_reverse)
    expr: not forced_reverse
    within: 25 ticks
    # Fail-safe ticks hold the recovery timer (and send the fail-safe brake, not the recovery
    # throttle), so invalid inputs can stretch a recovery without bound: refuted with them. The
    # bound on the manoeuvre itself, recovery_bounded, is an invariant decided with fail-safe ticks.
    assume: valid_inputs
  - id: stop_and_recovery
    kind: reachable
    description: The stop latch (z4's) and the recovery latch (z6's) active together
    expr: stop_intent and forced_reverse
    expect: reachable
  - id: stop_latch_held
    kind: invariant
    description: The stop latch is released only after the full hold of T_stop + 1 ticks
    expr: pre(stop_intent) and not stop_intent implies pre(wait_step) >= T_stop
    expect: refuted

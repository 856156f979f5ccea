"""A small valid spec used as the base of the invalid-spec cases."""

MINI = """\
pss: 1
name: mini
version: "0.1"
tick: 0.1 s
parameters:
  v_limit: {value: 7.5, unit: km/h, range: [0, 30], description: limit}
  T_hold: {value: 3, unit: ticks, description: hold}
  eps: {value: 1.0e-5, description: deadband}
inputs:
  vx: {type: real, unit: m/s, range: [-50, 50]}
  x: {type: real, unit: m, range: [-1000, 1000]}
  gear: {type: int, range: [-1, 10]}
  throttle: {type: real, range: [0, 1]}
  brake: {type: real, range: [0, 1]}
  reverse: {type: bool}
derived:
  speed: {expr: abs(vx), unit: km/h}
variables:
  count: {type: counter}
  latched: {type: flag}
commands: [throttle, brake, reverse]
states:
  z1: {title: Nominal}
  z2: {title: Limit}
default_state: z1
guards:
  u1: {expr: speed >= v_limit}
outputs:
  y1: {state: z1, set: {}}
  y2: {state: z2, set: {throttle: 0, brake: eps}}
rules:
  - id: R1
    when: u1
    do: [{apply: y2}, {set: {count: count + 1 tick}}]
    else: [{set: {count: 0}}]
  - id: R2
    when: count > T_hold
    do: [{set: {latched: true}}]
failsafe:
  set: {throttle: 0, brake: 1, reverse: false}
"""

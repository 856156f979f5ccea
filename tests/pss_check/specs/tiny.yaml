pss: 1
name: tiny
version: "0.1"
description: tiny
tick: 0.1 s
parameters:
  v_lim: {value: 5.0, unit: m/s, range: [0, 10], description: lim}
  N: {value: 3, unit: ticks, range: [0, 10], description: n}
inputs:
  v: {type: real, unit: m/s, range: [0, 20], description: v}
  throttle: {type: real, range: [0, 1], description: t}
variables:
  c: {type: counter, description: c}
  latch: {type: flag, description: l}
commands: [throttle]
states:
  z1: {title: a, description: a}
  z2: {title: b, description: b}
  z3: {title: c, description: c}
default_state: z1
guards:
  u1: {expr: v >= v_lim, description: fast}
outputs:
  y2: {state: z2, set: {throttle: 0}, description: cut}
  y3: {state: z3, set: {throttle: 0.5}, description: latch}
rules:
  - id: R1
    description: count
    when: u1
    do: [{set: {c: c + 1 tick}}]
    else: [{set: {c: 0}}]
  - id: R2
    description: latch
    when: c > N
    do: [{set: {latch: true}}]
  - id: R3
    description: latch out
    when: latch
    do: [{apply: y3}]
  - id: R4
    description: cut
    when: u1
    do: [{apply: y2}]
failsafe:
  description: fs
  set: {throttle: 0}
properties:
  - id: cut
    kind: invariant
    expr: v >= v_lim implies throttle == 0
  - id: latch_reach
    kind: reachable
    expr: mode == z3
  - id: back
    kind: response
    trigger: mode == z2
    expr: mode == z1
    within: 2 ticks

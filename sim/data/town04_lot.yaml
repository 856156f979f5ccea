# Kinematic replica of the CARLA Town04_Opt parking lot used by E2E Parking and the PSS paper.
# Ground truth: shared/reference/e2e_parking_reference.md sections 1, 2 and 5.
# Units: metres, degrees. Frame: CARLA world frame (left-handed; +yaw turns +x toward +y).
name: town04_lot
slot_z_m: 0.3                       # every slot centre has z = 0.3 (reference 1.1)
rows_x_m: [298.5, 290.9, 280.0, 272.5]   # rows 1..4
slots_y_m: [-235.73, -232.73, -229.53, -226.43, -223.43, -220.23, -217.23, -214.03,
            -210.73, -207.30, -204.23, -201.03, -198.03, -194.90, -191.53, -188.20]
slot_size_m: {along_x: 5.5, across_y: 3.1}   # target mask of the BEV ground truth (reference 1.1)
bounds_m: {x_min: 264.0, x_max: 304.0, y_min: -241.0, y_max: -178.0}  # strict (reference 1.2)
aisle_x_m: 285.6                    # ego drives along the aisle at this x (reference 2.1)
sidewalk_side: low_y                # sidewalk and road beyond slots x-1 (reference 1.5)
ego_start_z_m: 0.32682
eval:
  first_target_index: 16            # slot 2-1 (reference 1.3)
  target_step: 2
  num_tasks: 16
  attempts_per_slot: 6
  half_range_m: 7.0                 # y range g +- 7 (repo A, reference 2.1)
  low_y_special: {g_min: -236.0, g_max: -235.0, y_min: -241.0}
  yaw_first_half_deg: 90.0
  yaw_second_half_deg: -90.0
static_vehicles:
  count_min: 21                     # random.randint(int(64/3), 64-1)
  count_max: 63
  yaw_choices_deg: [180, 0]
  min_bev_side_m: 1.0               # BEV draws each side at least 1 m (reference 5.1)
  # ASSUMED footprint table (not in the reference): approximate bounding-box sizes of CARLA
  # 0.9.11 four-wheel blueprints from public listings; the replica draws from this list with
  # random.choice exactly where the reference draws the blueprint. Weights are implicit
  # (one entry per blueprint): 19 cars, 3 vans/SUVs, 2 trucks.
  footprints:
    - {name: vehicle.audi.a2,                 kind: car,   length_m: 3.71, width_m: 1.79}
    - {name: vehicle.audi.etron,              kind: car,   length_m: 4.86, width_m: 2.03}
    - {name: vehicle.audi.tt,                 kind: car,   length_m: 4.18, width_m: 1.99}
    - {name: vehicle.bmw.grandtourer,         kind: car,   length_m: 4.61, width_m: 2.24}
    - {name: vehicle.chevrolet.impala,        kind: car,   length_m: 5.36, width_m: 2.03}
    - {name: vehicle.citroen.c3,              kind: car,   length_m: 3.99, width_m: 1.85}
    - {name: vehicle.dodge_charger.police,    kind: car,   length_m: 4.97, width_m: 2.04}
    - {name: vehicle.jeep.wrangler_rubicon,   kind: van,   length_m: 3.87, width_m: 1.91}
    - {name: vehicle.lincoln.mkz2017,         kind: car,   length_m: 4.90, width_m: 2.24}
    - {name: vehicle.mercedes-benz.coupe,     kind: car,   length_m: 5.03, width_m: 2.15}
    - {name: vehicle.mini.cooperst,           kind: car,   length_m: 3.81, width_m: 1.97}
    - {name: vehicle.mustang.mustang,         kind: car,   length_m: 4.72, width_m: 1.89}
    - {name: vehicle.nissan.micra,            kind: car,   length_m: 3.63, width_m: 1.85}
    - {name: vehicle.nissan.patrol,           kind: van,   length_m: 4.60, width_m: 1.93}
    - {name: vehicle.seat.leon,               kind: car,   length_m: 4.19, width_m: 1.81}
    - {name: vehicle.tesla.model3,            kind: car,   length_m: 4.79, width_m: 2.16}
    - {name: vehicle.toyota.prius,            kind: car,   length_m: 4.51, width_m: 2.01}
    - {name: vehicle.volkswagen.t2,           kind: van,   length_m: 4.47, width_m: 2.07}
    - {name: vehicle.bmw.isetta,              kind: car,   length_m: 2.21, width_m: 1.48}
    - {name: vehicle.lincoln.mkz2020,         kind: car,   length_m: 4.89, width_m: 2.23}
    - {name: vehicle.mercedes-benz.coupe2020, kind: car,   length_m: 4.74, width_m: 2.10}
    - {name: vehicle.mini.cooperst2021,       kind: car,   length_m: 3.88, width_m: 2.01}
    - {name: vehicle.carlamotors.carlacola,   kind: truck, length_m: 5.20, width_m: 2.61}
    - {name: vehicle.tesla.cybertruck,        kind: truck, length_m: 6.27, width_m: 2.39}
# ASSUMED static obstacles (no coordinates exist in the reference code; reference 1.5).
# Lamp posts (docs/sim.md, "Lamp posts"): the papers show posts near 2-9 and 3-9 and a car
# hitting one while reversing into 3-9; the data-generation comment has one post shadow fall on
# 3-8 and, with the mirrored sun azimuth, on 3-10, so the post stands on slot 9's centre line.
# Each post is in the middle of the ~2.1 m strip behind its row, on the slot-9 axis: a car that
# reverses past the slot end touches it after 1.23-1.28 m, before the parked car of the next row
# (>= 2.0 m), while a correctly parked car keeps that 1.2 m of clearance.
lamp_posts:                         # square posts, side 0.3 m, in the strip behind the rows
  enabled: true
  side_m: 0.3
  positions_m:
    - {near: "2-9", x: 294.70, y: -210.73}    # between rows 1 and 2, behind slot 2-9's centre
    - {near: "3-9", x: 276.25, y: -210.73}    # between rows 3 and 4, behind slot 3-9's centre
curbs:                              # sidewalk edge at the low-y end, open where the aisle is
  enabled: true
  y_edge_m: -240.5                  # curb face (high-y side)
  depth_m: 0.3                      # extends toward -y
  segments_x_m: [[264.0, 283.0], [288.2, 304.0]]

# Hard views for the fixed sensors, none with an initial guess (issue: no initial guess). A plain
# 24 m corridor opens into a hall with one pillar; a room above the corridor is reached only by
# a door. The robot drives the corridor, loops around the pillar and comes back.
#  - sensor 0: the middle of the plain corridor: two parallel walls only, nothing along it in
#    range. Its static view cannot place it along the corridor; the robot's body can.
#  - sensor 1: inside the room, facing the door: it sees the corridor only through the door,
#    and its room is a place the robot never enters.
#  - sensor 2: a sparse view in the hall: one pillar and short pieces of walls.
#  - sensor 3: mounted low beside the path: the robot's body blocks much of its view when near.
#  - sensor 4: an ordinary view, but its clock is 80 ms ahead of the robot's.
# Schema: config/scenarios/README.md. Units: metres and degrees.
name: views
lead_in: 3.0
lead_out: 1.0

world:
  polylines:
    # corridor (y from -1.1 to 1.1) with the door to the room (x 15.0 .. 16.0), then the hall
    # (door niches 0.3 m deep at x 0.8 .. 1.6 and 15.5 .. 16.5 below, 1.5 .. 2.3 and 19.5 .. 20.3
    # above: features for the robot's SLAM, all beyond sensor 0's 5.6 m)
    - {closed: false, points: [[23.0, -1.1], [16.5, -1.1], [16.5, -1.4], [15.5, -1.4], [15.5, -1.1],
                               [1.6, -1.1], [1.6, -1.4], [0.8, -1.4], [0.8, -1.1], [-1.0, -1.1],
                               [-1.0, 1.1], [1.5, 1.1], [1.5, 1.4], [2.3, 1.4], [2.3, 1.1], [15.0, 1.1]]}
    - {closed: false, points: [[16.0, 1.1], [19.5, 1.1], [19.5, 1.4], [20.3, 1.4], [20.3, 1.1], [23.0, 1.1]]}
    - {closed: false, points: [[23.0, 1.1], [23.0, 4.0], [31.0, 4.0], [31.0, -4.0], [23.0, -4.0], [23.0, -1.1]]}
    # the room above the corridor
    - {closed: false, points: [[15.0, 1.1], [13.0, 1.1], [13.0, 6.0], [19.0, 6.0], [19.0, 1.1], [16.0, 1.1]]}
  boxes:
    - {center: [14.0, 5.5], size: [1.2, 0.6]}   # a desk in the room
    - {center: [18.4, 3.0], size: [0.6, 1.5]}   # a cabinet in the room
  circles:
    - {center: [27.0, 0.0], radius: 0.2}        # the hall's pillar

robot:
  start: {x: 0.0, y: 0.0, yaw_deg: 0.0}
  waypoints: [[2.5, 0.0], [3.5, -0.45], [5.0, 0.0], [22.0, 0.0], [25.0, -2.0], [29.0, -2.0],
              [29.0, 2.0], [25.0, 2.0], [24.0, 0.0], [0.0, 0.0]]
  speed: 0.4
  angular_speed_deg: 40
  laser_pose: {x: 0.15, y: 0.0, yaw_deg: 0.0}
  laser: {fov_deg: 270, beams: 1081, range_min: 0.1, range_max: 30.0, noise: 0.01, rate: 20}
  odometry: {trans_pct: 1.5, rot_deg_per_m: 0.8, noise_xy: 0.002, noise_yaw_deg: 0.05, rate: 50}
  footprint: [[-0.2275, -0.1905], [0.2275, -0.1905], [0.2275, 0.1905], [-0.2275, 0.1905]]  # Pioneer 3-DX

sensors:  # URG-04LX, no initial_pose: the robot finds them
  - id: 0
    frame: sensor_0
    scan_topic: /sensor_0/scan
    actual: {x: 9.0, y: -1.05, yaw_deg: 90.0}
    monitoring_range: 5.0
    laser: {fov_deg: 240, beams: 683, range_min: 0.02, range_max: 5.6, noise: 0.01, rate: 10}
  - id: 1
    frame: sensor_1
    scan_topic: /sensor_1/scan
    actual: {x: 16.2, y: 3.4, yaw_deg: -100.0}
    monitoring_range: 5.0
    laser: {fov_deg: 240, beams: 683, range_min: 0.02, range_max: 5.6, noise: 0.01, rate: 10}
  - id: 2
    frame: sensor_2
    scan_topic: /sensor_2/scan
    actual: {x: 27.0, y: 3.95, yaw_deg: -90.0}
    monitoring_range: 5.0
    laser: {fov_deg: 240, beams: 683, range_min: 0.02, range_max: 5.6, noise: 0.01, rate: 10}
  - id: 3
    frame: sensor_3
    scan_topic: /sensor_3/scan
    actual: {x: 3.5, y: -1.05, yaw_deg: 80.0}
    monitoring_range: 5.0
    laser: {fov_deg: 240, beams: 683, range_min: 0.02, range_max: 5.6, noise: 0.01, rate: 10}
  - id: 4
    frame: sensor_4
    scan_topic: /sensor_4/scan
    actual: {x: 21.0, y: -1.05, yaw_deg: 95.0}
    monitoring_range: 5.0
    clock_offset: 0.08
    laser: {fov_deg: 240, beams: 683, range_min: 0.02, range_max: 5.6, noise: 0.01, rate: 10}

people:
  - {waypoints: [[1.0, 0.6], [21.0, 0.6]], speed: 1.0, radius: 0.2}
  - {waypoints: [[24.0, 3.0], [30.0, -3.0]], speed: 0.8, radius: 0.2, start_time: 20}

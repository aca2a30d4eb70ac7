# The built-in scenario: the corridor loop of Hashikawa & Morioka (IJSSIS 2015), Fig. 10.
# A rectangular corridor around a central block; the robot starts at the origin facing +x (the
# map frame is the robot's start pose), drives the loop (about 28 m) and passes four fixed
# URG-04LX sensors at the corners. Sensor poses and initial guesses are the paper's Tables 1-4.
# People walk along every corridor and are seen by all lasers. Units: metres and degrees.
# Schema: config/scenarios/README.md.
name: paper_corridor
lead_in: 3.0     # the robot waits while the fixed sensors start their local maps
lead_out: 1.0

world:
  polylines:
    - {closed: true, points: [[-0.8, -6.8], [8.8, -6.8], [8.8, 0.9], [-0.8, 0.9]]}  # outer walls
    - {closed: true, points: [[1.6, -4.3], [3.6, -4.3], [3.6, -4.0], [4.5, -4.0], [4.5, -4.3],
                              [6.5, -4.3], [6.5, -2.9], [6.2, -2.9], [6.2, -2.0], [6.5, -2.0],
                              [6.5, -1.0], [4.2, -1.0], [4.2, -1.3], [3.3, -1.3], [3.3, -1.0],
                              [1.6, -1.0], [1.6, -2.2], [1.9, -2.2], [1.9, -3.1], [1.6, -3.1]]}  # central block with door niches
  boxes:   # cabinets, desks and a vending machine against the walls
    - {center: [2.5, 0.7], size: [1.0, 0.4]}
    - {center: [5.0, -1.2], size: [0.8, 0.4]}
    - {center: [8.55, -2.0], size: [0.5, 1.2]}
    - {center: [8.6, -4.0], size: [0.4, 0.8], yaw_deg: 5}
    - {center: [5.0, -6.55], size: [1.2, 0.5]}
    - {center: [1.8, -6.6], size: [0.8, 0.4]}
    - {center: [-0.55, -3.0], size: [0.5, 1.0]}
  circles: # pillars
    - {center: [6.2, 0.6], radius: 0.15}
    - {center: [6.75, -3.5], radius: 0.15}
    - {center: [3.0, -4.55], radius: 0.2}
    - {center: [1.35, -2.5], radius: 0.15}

robot:   # Pioneer 3-DX with a UTM-30LX on base_link
  start: {x: 0.0, y: 0.0, yaw_deg: 0.0}
  waypoints: [[7.5, 0.0], [7.5, -5.3], [0.7, -5.3], [0.7, 0.0], [4.0, 0.0]]
  speed: 0.4               # m/s
  angular_speed_deg: 40    # deg/s, turning in place at the corners
  laser_pose: {x: 0.15, y: 0.0, yaw_deg: 0.0}
  laser: {fov_deg: 270, beams: 1081, range_min: 0.1, range_max: 30.0, noise: 0.01, rate: 20}
  odometry: {trans_pct: 1.5, rot_deg_per_m: 0.8, noise_xy: 0.002, noise_yaw_deg: 0.05, rate: 50}

sensors:  # URG-04LX: 240 deg, 683 beams, 5.6 m, 10 Hz; the paper's 5 m monitoring range
  - id: 0
    frame: sensor_0
    scan_topic: /sensor_0/scan
    actual: {x: 0.0, y: 0.5, yaw_deg: -90.0}
    initial_pose: {x: 0.3, y: -0.8, yaw_deg: -90.0}
    initial_sigma: {xy: 0.8, yaw_deg: 10.0}
    monitoring_range: 5.0
    laser: {fov_deg: 240, beams: 683, range_min: 0.02, range_max: 5.6, noise: 0.01, rate: 10}
  - id: 1
    frame: sensor_1
    scan_topic: /sensor_1/scan
    actual: {x: 8.105, y: 0.5, yaw_deg: 0.0}
    initial_pose: {x: 8.4, y: 0.8, yaw_deg: 0.0}
    initial_sigma: {xy: 0.8, yaw_deg: 10.0}
    monitoring_range: 5.0
    laser: {fov_deg: 240, beams: 683, range_min: 0.02, range_max: 5.6, noise: 0.01, rate: 10}
  - id: 2
    frame: sensor_2
    scan_topic: /sensor_2/scan
    actual: {x: 8.105, y: -6.43, yaw_deg: 180.0}
    initial_pose: {x: 7.8, y: -6.0, yaw_deg: 180.0}
    initial_sigma: {xy: 0.8, yaw_deg: 10.0}
    monitoring_range: 5.0
    laser: {fov_deg: 240, beams: 683, range_min: 0.02, range_max: 5.6, noise: 0.01, rate: 10}
  - id: 3
    frame: sensor_3
    scan_topic: /sensor_3/scan
    actual: {x: 0.0, y: -5.93, yaw_deg: 90.0}
    initial_pose: {x: 0.3, y: -5.6, yaw_deg: 90.0}
    initial_sigma: {xy: 0.8, yaw_deg: 10.0}
    monitoring_range: 5.0
    laser: {fov_deg: 240, beams: 683, range_min: 0.02, range_max: 5.6, noise: 0.01, rate: 10}

people:   # walking back and forth along the corridors
  - {waypoints: [[0.5, -0.5], [7.8, -0.5]], speed: 1.0, radius: 0.2}
  - {waypoints: [[8.2, 0.3], [8.2, -6.2]], speed: 0.8, radius: 0.22, start_time: 10}
  - {waypoints: [[7.5, -5.9], [0.6, -5.9]], speed: 1.1, radius: 0.2}
  - {waypoints: [[0.2, -1.2], [0.2, -4.8]], speed: 0.9, radius: 0.2, start_time: 20}

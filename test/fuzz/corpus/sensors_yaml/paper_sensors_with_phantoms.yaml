# The paper scenario's four sensors (initial guesses of config/scenarios/paper_corridor.yaml) plus
# two that must end `unseen` without disturbing anything: sensor 8 publishes nothing at all, sensor 9
# publishes nothing and stands where the robot never goes.
sensors:
  - {id: 0, frame: sensor_0, scan_topic: /sensor_0/scan, initial_pose: {x: 0.3, y: -0.8, yaw_deg: -90}, initial_sigma: {xy: 0.8, yaw_deg: 10}, monitoring_range: 5}
  - {id: 1, frame: sensor_1, scan_topic: /sensor_1/scan, initial_pose: {x: 8.4, y: 0.8, yaw_deg: 0}, initial_sigma: {xy: 0.8, yaw_deg: 10}, monitoring_range: 5}
  - {id: 2, frame: sensor_2, scan_topic: /sensor_2/scan, initial_pose: {x: 7.8, y: -6.0, yaw_deg: 180}, initial_sigma: {xy: 0.8, yaw_deg: 10}, monitoring_range: 5}
  - {id: 3, frame: sensor_3, scan_topic: /sensor_3/scan, initial_pose: {x: 0.3, y: -5.6, yaw_deg: 90}, initial_sigma: {xy: 0.8, yaw_deg: 10}, monitoring_range: 5}
  - {id: 8, frame: sensor_8, scan_topic: /sensor_8/scan, initial_pose: {x: 4.0, y: 0.5, yaw_deg: -90}, monitoring_range: 5}
  - {id: 9, frame: sensor_9, scan_topic: /sensor_9/scan, initial_pose: {x: 40.0, y: 40.0, yaw_deg: 0}, monitoring_range: 5}

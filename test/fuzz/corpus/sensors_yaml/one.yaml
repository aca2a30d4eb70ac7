sensors:
  - id: 1
    initial_pose: {x: 1, y: 2, yaw_deg: 90}
    initial_sigma: {xy: 0.5, yaw_deg: 10}

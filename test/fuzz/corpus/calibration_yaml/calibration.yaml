# ispace_mapshare calibration: fixed sensor poses in the map frame.
# pose: metres and degrees; covariance: 3x3 row-major over x, y, yaw (m, rad).
frame_id: map
sensors:
  - id: 0
    frame: sensor_0
    pose: {x: -0.01093780086, y: 0.5348414622, yaw_deg: -90.2450642}
    covariance: [0.0002884869991, 1.614402905e-05, -2.455747061e-06, 1.614402905e-05, 2.73927922e-06, -5.526982256e-07, -2.455747061e-06, -5.526982256e-07, 1.164809327e-07]
    matched_cells: 12829
    slope_diff_deg: .nan
    state: converged
  - id: 1
    frame: sensor_1
    pose: {x: 8.128349191, y: 0.4653940657, yaw_deg: 0.08130300888}
    covariance: [0.1323606451, -0.07634268, -0.03255506908, -0.07634268, 0.2591408125, 0.03560642661, -0.03255506908, 0.03560642661, 0.009634293842]
    matched_cells: 4287
    slope_diff_deg: 5.464972
    state: tracking
  - id: 2
    frame: sensor_2
    pose: {x: 8.128298495, y: -6.459936827, yaw_deg: -179.8400379}
    covariance: [0.0001787114981, 0.001761719006, 0.0003622690513, 0.001761719006, 0.02099490029, 0.004309640372, 0.0003622690513, 0.004309640372, 0.0008851398514]
    matched_cells: 6913
    slope_diff_deg: .nan
    state: tracking
  - id: 3
    frame: sensor_3
    pose: {x: -0.01213306663, y: -5.96895435, yaw_deg: 90.15567433}
    covariance: [0.005863070558, 0.002278606214, -0.0006983772611, 0.002278606214, 0.00205175222, -0.0006405492917, -0.0006983772611, -0.0006405492917, 0.0002297384697]
    matched_cells: 7585
    slope_diff_deg: .nan
    state: tracking
  - id: 8
    frame: sensor_8
    pose: {x: 4, y: 0.5, yaw_deg: -90}
    covariance: [0.25, 0, 0, 0, 0.25, 0, 0, 0, 0.03046174198]
    matched_cells: 0
    slope_diff_deg: .nan
    state: unseen
  - id: 9
    frame: sensor_9
    pose: {x: 40, y: 40, yaw_deg: 0}
    covariance: [0.25, 0, 0, 0, 0.25, 0, 0, 0, 0.03046174198]
    matched_cells: 0
    slope_diff_deg: .nan
    state: unseen

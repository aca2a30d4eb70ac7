# Profile "paper" (config/paper.yaml + config/paper.ini): the paper's 5 m robot range. Parameters of
# mapshare_slam_node and sensor_pose_node (loaded into each node's private namespace by
# mapshare.launch profile:=paper; a key one node does not know is ignored by it; mapshare_replay
# --profile paper reads max_range and particles). Frames, the
# sensors file, the ini and the mode are launch arguments. Reload: restart the node (there is no
# dynamic_reconfigure on Debian): `rosnode kill /sensor_pose_node` and relaunch, or change a
# value with `rosparam set` before the launch.

# --- mapshare_slam_node ---
particles: 0                  # 0 = the ini's sampleSize (30)
max_range: 5.0                # robot laser range used (m); the paper used 5 m of the UTM-30LX
map_update_interval: 2.0      # s between /map publications
transform_publish_period: 0.05  # s between map -> odom broadcasts
transform_tolerance: 0.1      # map -> odom is stamped this far ahead (s), like gmapping
map_file_prefix: map          # ~save_map writes <prefix>.pgm and <prefix>.yaml
save_on_shutdown: true        # both nodes: the SLAM node saves the map, the companion the
                              # calibration (to output_dir) when they stop
companion: sensor_pose_node   # where the sensor estimates (with the term inputs: pose,
                              # confidence, slope term, monitoring range) and local maps come from

# --- sensor_pose_node ---
comparison_distance: 0.5      # robot travel between two comparisons of one sensor (m)
sensor_particles: 30          # particles of each sensor's filter (the paper: 30)
robot_max_range: 5.0          # robot scan points beyond this are not compared (m)
tf_rate: 10.0                 # Hz of map -> sensor on /tf while a sensor is tracking
publish_rate: 2.0             # Hz of ~sensor_particles and ~markers (~sensors is sent at once
                              # after every comparison, local map change and trajectory)
robot_pose_topic: mapshare_slam_node/pose  # the SLAM node's pose of each scan, paired with the
                              # scan by stamp; "" = use TF map -> base_link (another SLAM)
trajectory_topic: mapshare_slam_node/trajectory  # re-evaluate the sensors on it; "" = never
poses_service: mapshare_slam_node/poses_at  # asked on each trajectory for the poses at
                              # this node's stamps; "" = the trajectory's own poses

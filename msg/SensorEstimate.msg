# Current estimate of one fixed sensor's pose in the map frame.
uint8 UNSEEN=0      # the robot has not been in this sensor's monitoring area yet
uint8 TRACKING=1    # comparisons are running, the estimate is still moving
uint8 CONVERGED=2   # the particle spread is below the convergence thresholds
uint8 UNOBSERVABLE=3  # the joint refinement found a direction the sensor's view does not constrain
uint8 INCONSISTENT=4  # the robot's scans fall where the sensor saw free space: a wrong estimate
uint8 AMBIGUOUS=5     # two places of the robot's map fit the sensor's view about equally

int32 id
string frame_id                             # the sensor's own frame (e.g. sensor_0)
geometry_msgs/PoseWithCovariance pose       # in the map frame; 6x6 covariance (x, y, yaw used)
uint8 state
uint32 comparisons                          # comparisons run so far
uint32 matched_cells                        # robot scan points on occupied local-map cells, last comparison
float32 match_ratio                         # matched_cells / robot scan points inside the local map
float32 slope_diff_deg                      # slope difference at the estimate, last comparison (NaN if none)
# What the robot's particle filter uses for this sensor (decided once, by the companion's core;
# the SLAM node selects the sensors in range with it and adds the plugin term).
geometry_msgs/Pose term_pose                # the filter's best particle (the paper's choice)
float64 term_confidence                     # in [0, 1]; 0 = the sensor does not pull the robot
bool term_slope                             # false = matched cells only (mode count_only)
float64 monitoring_range                    # m

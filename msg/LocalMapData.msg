# A fixed sensor's static local map with everything the comparisons need, so that a map that
# crossed the network compares exactly as the one built where the scans arrived. (An
# OccupancyGrid keeps only probabilities; centroids and hit counts would be lost.)
Header header                # frame_id = the sensor's frame; stamp = when it was built
uint32 scans                 # sensor scans the map was built from
float64 resolution           # m per cell
float64 origin_x             # cell (0, 0) starts here, in the sensor frame (no rotation)
float64 origin_y
uint32 width
uint32 height
float32[] log_odds           # width * height, row-major (row = y)
uint16[] hits                # times a cell was hit
float64[] centroid_x         # mean hit position per cell (the cell centre when never hit)
float64[] centroid_y
uint8[] observed             # 1 = the sensor ever observed the cell
# How static cells were derived (LocalMapFeatureParams).
float64 static_probability
int32 min_hits
float64 normal_radius
float64 nearest_radius
float64 tie_tolerance

Header header            # frame_id = map
SensorEstimate[] sensors

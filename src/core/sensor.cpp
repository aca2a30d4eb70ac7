#include "ispace_mapshare/core/sensor.h"

namespace ispace_mapshare {

const char* toString(SensorState s) {
  switch (s) {
    case SensorState::kUnseen:
      return "unseen";
    case SensorState::kTracking:
      return "tracking";
    case SensorState::kConverged:
      return "converged";
    case SensorState::kUnobservable:
      return "unobservable";
    case SensorState::kInconsistent:
      return "inconsistent";
    case SensorState::kAmbiguous:
      return "ambiguous";
  }
  return "unknown";
}

bool parseSensorState(const std::string& s, SensorState& out) {
  for (SensorState st : {SensorState::kUnseen, SensorState::kTracking, SensorState::kConverged,
                         SensorState::kUnobservable, SensorState::kInconsistent,
                         SensorState::kAmbiguous}) {
    if (s == toString(st)) {
      out = st;
      return true;
    }
  }
  return false;
}

}  // namespace ispace_mapshare

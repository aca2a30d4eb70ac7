#include "ispace_mapshare/io/map_io.h"

#include <cmath>
#include <iomanip>
#include <sstream>

#include "ispace_mapshare/io/calibration.h"

namespace ispace_mapshare {

void saveMapServerMap(const GridMap& m, const std::string& prefix, const MapServerThresholds& t) {
  std::ostringstream pgm;
  pgm << "P5\n# CREATOR: ispace_mapshare " << std::fixed << std::setprecision(3) << m.resolution
      << " m/pix\n"
      << m.width << " " << m.height << "\n255\n";
  std::string data(static_cast<size_t>(m.width) * m.height, '\0');
  // PGM row 0 is the top of the map (largest y), as map_saver writes it.
  for (int y = 0; y < m.height; ++y)
    for (int x = 0; x < m.width; ++x) {
      const int v = trinary(m.at(x, y), t);
      const unsigned char c = v == 100 ? 0 : (v == 0 ? 254 : 205);
      data[static_cast<size_t>(m.height - 1 - y) * m.width + x] = static_cast<char>(c);
    }
  writeFileAtomic(prefix + ".pgm", pgm.str() + data);
  const auto slash = prefix.find_last_of('/');
  const std::string image =
      slash == std::string::npos ? prefix + ".pgm" : prefix.substr(slash + 1) + ".pgm";
  std::ostringstream y;
  y << std::setprecision(10) << "image: " << image << "\nresolution: " << m.resolution
    << "\norigin: [" << m.origin_x << ", " << m.origin_y
    << ", 0.0]\nnegate: 0\noccupied_thresh: " << t.occupied << "\nfree_thresh: " << t.free << "\n";
  writeFileAtomic(prefix + ".yaml", y.str());
}

void saveLocalMapCounts(const LocalMapBuilder& b, const std::string& path) {
  writeFileAtomic(path, b.serialize());
}

void loadLocalMapCounts(LocalMapBuilder& b, const std::string& path) {
  b.deserialize(readFile(path), path);
}

}  // namespace ispace_mapshare

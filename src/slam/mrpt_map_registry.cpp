#include "ispace_mapshare/slam/mrpt_map_registry.h"

#include <mrpt/config/CConfigFile.h>
#include <mrpt/maps/TMetricMapTypesRegistry.h>
#include <mrpt/maps/registerAllClasses.h>
#include <mrpt/system/filesystem.h>
#include <mrpt/system/os.h>

#include <algorithm>
#include <sstream>

#include "ispace_mapshare/core/names.h"

namespace ispace_mapshare {

std::vector<std::string> requestedMapTypes(const std::string& ini_file,
                                           const std::string& section) {
  if (!mrpt::system::fileExists(ini_file))
    throw MapTypeError("ini file '" + ini_file + "' does not exist");
  mrpt::config::CConfigFile ini(ini_file);
  if (!ini.sectionExists(section))
    throw MapTypeError("ini file '" + ini_file + "' has no [" + section + "] section");
  std::vector<std::string> keys, out;
  ini.getAllKeys(section, keys);
  const std::string suffix = "_count";
  for (const auto& k : keys) {
    if (k.size() <= suffix.size() ||
        k.compare(k.size() - suffix.size(), suffix.size(), suffix) != 0)
      continue;
    if (ini.read_int(section, k, 0) > 0) out.push_back(k.substr(0, k.size() - suffix.size()));
  }
  return out;
}

namespace {
// MRPT's own map types register from mrpt-maps' static initialisers, which --as-needed linking
// may drop from a binary that does not otherwise use mrpt-maps: register them explicitly.
void ensureMrptMapsRegistered() { mrpt::maps::registerAllClasses_mrpt_maps(); }
}  // namespace

bool isMapTypeRegistered(const std::string& name) {
  ensureMrptMapsRegistered();
  const auto& all = mrpt::maps::internal::TMetricMapTypesRegistry::Instance().getAllRegistered();
  return all.count(name) > 0;
}

std::vector<std::string> registeredMapTypes() {
  ensureMrptMapsRegistered();
  std::vector<std::string> out;
  for (const auto& kv :
       mrpt::maps::internal::TMetricMapTypesRegistry::Instance().getAllRegistered())
    out.push_back(kv.first);
  return out;
}

void checkRequestedMapTypes(const std::string& ini_file, const std::string& section) {
  // A misspelt count key ("distributedSensorsMap_cuont") is not a count key at all: MRPT would
  // ignore it and run without that map. Anything within two edits of "<type>_count" is one.
  mrpt::config::CConfigFile ini(ini_file);
  std::vector<std::string> keys, counts;
  ini.getAllKeys(section, keys);
  for (const auto& t : registeredMapTypes())
    if (t.find("::") == std::string::npos) counts.push_back(t + "_count");
  for (const auto& k : keys) {
    if (std::find(counts.begin(), counts.end(), k) != counts.end()) continue;
    const std::string near = closestName(k, counts);
    if (!near.empty() && editDistance(k, near) <= 2)
      throw MapTypeError("ini '" + ini_file + "' [" + section + "] has the unknown key '" + k +
                         "' (did you mean '" + near + "'?); MRPT would silently ignore it");
  }
  for (const auto& name : requestedMapTypes(ini_file, section)) {
    // Keys like "likelihoodMapSelection" never end in _count; anything else that does must be a
    // map.
    if (isMapTypeRegistered(name)) continue;
    std::ostringstream msg;
    msg << "ini '" << ini_file << "' [" << section << "] asks for '" << name
        << "_count' but no MRPT map type '" << name << "' is registered";
    if (name == "distributedSensorsMap")
      msg << ": the ispace_mapshare MRPT plugin (libispace_mapshare_mrpt_plugin.so) is not loaded";
    msg << ". MRPT would silently ignore this line.";
    throw MapTypeError(msg.str());
  }
}

void loadMrptPlugin(const std::string& path) {
  std::string err;
  if (!mrpt::system::fileExists(path))
    throw MapTypeError("MRPT plugin '" + path + "' does not exist");
  if (!mrpt::system::loadPluginModule(path, err))
    throw MapTypeError("cannot load MRPT plugin '" + path + "': " + err);
}

std::string defaultPluginPath() { return ISPACE_MAPSHARE_PLUGIN_PATH; }

}  // namespace ispace_mapshare

#include "ispace_mapshare/io/yaml_util.h"

#include <cmath>
#include <iostream>

#include "ispace_mapshare/core/names.h"

namespace ispace_mapshare {
namespace yaml_util {

std::string describe(const YAML::Node& n) {
  if (!n.IsDefined()) return "(missing)";
  if (n.IsScalar()) return "'" + n.Scalar() + "'";
  if (n.IsSequence()) return "(a list)";
  if (n.IsMap()) return "(a map)";
  return "(null)";
}

YAML::Node load(const std::string& text, const std::string& src) {
  try {
    return YAML::Load(text);
  } catch (const YAML::ParserException& e) {
    throw ConfigError(src, "(syntax)", std::string("malformed YAML: ") + e.what());
  }
}

double getDouble(const YAML::Node& parent, const std::string& name, const std::string& key,
                 const std::string& src, bool required, double def) {
  const YAML::Node n = parent[name];
  if (!n.IsDefined() || n.IsNull()) {
    if (required) throw ConfigError(src, key, "is required (a number)");
    return def;
  }
  double v;
  try {
    v = n.as<double>();
  } catch (const YAML::Exception&) {
    throw ConfigError(src, key, "value " + describe(n) + " is not a number");
  }
  if (!std::isfinite(v)) throw ConfigError(src, key, "value " + describe(n) + " is not finite");
  return v;
}

double getPositive(const YAML::Node& parent, const std::string& name, const std::string& key,
                   const std::string& src, double def) {
  const double v = getDouble(parent, name, key, src, false, def);
  if (!(v > 0.0)) throw ConfigError(src, key, "value '" + std::to_string(v) + "' must be > 0");
  return v;
}

int getInt(const YAML::Node& parent, const std::string& name, const std::string& key,
           const std::string& src, bool required, int def) {
  const YAML::Node n = parent[name];
  if (!n.IsDefined() || n.IsNull()) {
    if (required) throw ConfigError(src, key, "is required (an integer)");
    return def;
  }
  try {
    return n.as<int>();
  } catch (const YAML::Exception&) {
    throw ConfigError(src, key, "value " + describe(n) + " is not an integer");
  }
}

bool getBool(const YAML::Node& parent, const std::string& name, const std::string& key,
             const std::string& src, bool def) {
  const YAML::Node n = parent[name];
  if (!n.IsDefined() || n.IsNull()) return def;
  try {
    return n.as<bool>();
  } catch (const YAML::Exception&) {
    throw ConfigError(src, key, "value " + describe(n) + " is not true/false");
  }
}

std::string getString(const YAML::Node& parent, const std::string& name, const std::string& key,
                      const std::string& src, bool required, const std::string& def) {
  const YAML::Node n = parent[name];
  if (!n.IsDefined() || n.IsNull()) {
    if (required) throw ConfigError(src, key, "is required (a string)");
    return def;
  }
  if (!n.IsScalar()) throw ConfigError(src, key, "value " + describe(n) + " is not a string");
  return n.Scalar();
}

std::vector<double> getNumbers(const YAML::Node& n, size_t count, const std::string& key,
                               const std::string& src) {
  if (!n.IsDefined() || !n.IsSequence() || n.size() != count)
    throw ConfigError(
        src, key,
        "value " + describe(n) + " must be a list of " + std::to_string(count) + " numbers");
  std::vector<double> out(count);
  for (size_t i = 0; i < count; ++i) {
    try {
      out[i] = n[i].as<double>();
    } catch (const YAML::Exception&) {
      throw ConfigError(src, key + "[" + std::to_string(i) + "]",
                        "value " + describe(n[i]) + " is not a number");
    }
    if (!std::isfinite(out[i]))
      throw ConfigError(src, key + "[" + std::to_string(i) + "]",
                        "value " + describe(n[i]) + " is not finite");
  }
  return out;
}

void checkKeys(const YAML::Node& n, const std::vector<std::string>& known,
               const std::string& prefix, const std::string& src) {
  if (!n.IsMap()) return;
  for (const auto& kv : n) {
    const std::string k = kv.first.as<std::string>();
    if (std::find(known.begin(), known.end(), k) != known.end()) continue;
    throw ConfigError(src, prefix + k,
                      "unknown key (did you mean '" + closestName(k, known) + "'?)");
  }
}

double getYawDeg(const YAML::Node& parent, const std::string& name, const std::string& key,
                 const std::string& src, bool required, double def) {
  const double v = getDouble(parent, name, key, src, required, def);
  if (std::fabs(v) > 360.0)
    throw ConfigError(src, key, "value '" + std::to_string(v) + "' must be in [-360, 360] degrees");
  const double step = kPi / 12.0;  // 15 degrees, in radians
  const double k = std::round(v / step);
  if (v != std::round(v) && k != 0.0 && std::fabs(v) <= 2.0 * kPi + 1e-9 &&
      std::fabs(v - k * step) < 2e-3)
    std::cerr << src << ": " << key << ": warning: " << v << " deg looks like radians ("
              << k * 15.0 << " deg?); yaw_deg is in degrees\n";
  return v;
}

Pose2 getPose(const YAML::Node& n, const std::string& key, const std::string& src) {
  if (!n.IsDefined() || !n.IsMap())
    throw ConfigError(src, key, "value " + describe(n) + " must be {x, y, yaw_deg}");
  checkKeys(n, {"x", "y", "yaw_deg"}, key + ".", src);
  return {getDouble(n, "x", key + ".x", src, true, 0), getDouble(n, "y", key + ".y", src, true, 0),
          wrapAngle(deg2rad(getYawDeg(n, "yaw_deg", key + ".yaw_deg", src, false, 0)))};
}

std::string readConfigFile(const std::string& path) {
  try {
    return readFile(path);
  } catch (const std::runtime_error& e) {
    throw ConfigError(path, "(file)", e.what());
  }
}

void checkFrame(const std::string& frame, const std::string& key, const std::string& src) {
  if (frame.empty()) throw ConfigError(src, key, "frame name is empty");
  if (frame[0] == '/')
    throw ConfigError(src, key, "value '" + frame + "' must not start with '/' (tf2)");
  if (frame.find_first_of(" \t") != std::string::npos)
    throw ConfigError(src, key, "value '" + frame + "' contains whitespace");
}

}  // namespace yaml_util
}  // namespace ispace_mapshare

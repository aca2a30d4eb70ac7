#include "ispace_mapshare/ros/tools/args.h"

#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <iostream>

namespace ispace_mapshare {
namespace args {

std::string ArgReader::value() {
  const std::string opt = option();
  if (i_ + 1 >= argc_) throw ArgError(opt + " needs a value");
  const std::string v = argv_[++i_];
  if (v.size() > 2 && v.compare(0, 2, "--") == 0)
    throw ArgError(opt + " needs a value, got the option '" + v + "'");
  return v;
}

double ArgReader::real(double min, double max) {
  const std::string opt = option();
  return parseReal(opt, value(), min, max);
}

int64_t ArgReader::integer(int64_t min, int64_t max) {
  const std::string opt = option();
  return parseInteger(opt, value(), min, max);
}

double parseReal(const std::string& option, const std::string& v, double min, double max) {
  char* end = nullptr;
  errno = 0;
  const double d = std::strtod(v.c_str(), &end);
  if (v.empty() || *end != '\0' || errno == ERANGE || !std::isfinite(d))
    throw ArgError(option + " '" + v + "' is not a number");
  if (d < min || d > max)
    throw ArgError(option + " '" + v + "' must be in [" + std::to_string(min) + ", " +
                   std::to_string(max) + "]");
  return d;
}

std::pair<double, double> parsePair(const std::string& option, const std::string& v,
                                    const std::string& format, double min_a, double max_a,
                                    double min_b, double max_b) {
  const auto comma = v.find(',');
  if (comma == std::string::npos) throw ArgError(option + " '" + v + "' must be " + format);
  return {parseReal(option, v.substr(0, comma), min_a, max_a),
          parseReal(option, v.substr(comma + 1), min_b, max_b)};
}

Parsed parseCommandLine(int argc, char** argv, const std::string& tool, const char* usage,
                        const std::function<void(const std::string&, ArgReader&)>& option,
                        const std::function<void()>& check) {
  ArgReader r(argc, argv);
  try {
    while (r.next()) {
      const std::string a = r.option();
      if (a == "-h" || a == "--help") {
        std::cout << usage;
        return Parsed::kHelp;
      }
      option(a, r);
    }
    check();
  } catch (const ArgError& e) {
    std::cerr << tool << ": " << e.what() << "\n" << usage;
    return Parsed::kError;
  }
  return Parsed::kOk;
}

void unknownOption(const std::string& option) {
  throw ArgError("unknown argument '" + option + "'");
}

int64_t parseInteger(const std::string& option, const std::string& v, int64_t min, int64_t max) {
  char* end = nullptr;
  errno = 0;
  const long long n = std::strtoll(v.c_str(), &end, 10);
  if (v.empty() || *end != '\0' || errno == ERANGE)
    throw ArgError(option + " '" + v + "' is not a whole number");
  if (n < min || n > max)
    throw ArgError(option + " '" + v + "' must be from " + std::to_string(min) + " to " +
                   std::to_string(max));
  return n;
}

void ensureWritableDir(const std::string& dir) {
  if (dir.empty()) throw ArgError("--out is empty");
  for (size_t k = 1; k <= dir.size(); ++k) {
    if (k < dir.size() && dir[k] != '/') continue;
    const std::string part = dir.substr(0, k);
    struct stat st;
    if (::stat(part.c_str(), &st) == 0) {
      if (!S_ISDIR(st.st_mode)) throw ArgError("--out '" + dir + "': '" + part + "' is a file");
      continue;
    }
    if (::mkdir(part.c_str(), 0755) != 0 && errno != EEXIST)
      throw ArgError("--out '" + dir + "': cannot create '" + part + "': " + std::strerror(errno));
  }
  if (::access(dir.c_str(), W_OK | X_OK) != 0)
    throw ArgError("--out '" + dir + "' is not writable: " + std::strerror(errno));
}

}  // namespace args
}  // namespace ispace_mapshare

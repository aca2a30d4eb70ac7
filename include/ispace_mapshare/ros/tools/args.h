/** \file
 * \brief Strict command-line values for the tools: the whole string must parse and be in range,
 * so "--particles 1e3" or "--seed -1" is an error that names the option, never 1 or 2^64 - 1.
 */
#pragma once

#include <cstdint>
#include <stdexcept>
#include <string>

namespace ispace_mapshare {
namespace args {

/** \brief A bad command line; the message names the option, the value and what is allowed. */
class ArgError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/** \brief Walks argv; value() takes the next word as the option's value (refusing a missing one
 * or one that is itself an option, e.g. "--out --no-figures"). */
class ArgReader {
 public:
  ArgReader(int argc, char** argv) : argc_(argc), argv_(argv) {}
  bool next() { return ++i_ < argc_; }
  const std::string option() const { return argv_[i_]; }
  std::string value();
  double real(double min, double max);
  int64_t integer(int64_t min, int64_t max);

 private:
  int argc_;
  char** argv_;
  int i_ = 0;
};

double parseReal(const std::string& option, const std::string& v, double min, double max);
int64_t parseInteger(const std::string& option, const std::string& v, int64_t min, int64_t max);

/** \brief Creates \a dir with its parents if needed and checks that a file can be written in it
 * (before any work: a replay must not fail after an hour on a read-only folder). */
void ensureWritableDir(const std::string& dir);

}  // namespace args
}  // namespace ispace_mapshare

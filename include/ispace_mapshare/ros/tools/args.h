/** \file
 * \brief Strict command-line values for the tools: the whole string must parse and be in range,
 * so "--particles 1e3" or "--seed -1" is an error that names the option, never 1 or 2^64 - 1.
 */
#pragma once

#include <cstdint>
#include <functional>
#include <stdexcept>
#include <string>
#include <utility>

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
/** \brief "A,B" as two reals in their ranges; \a format names the form in the error. */
std::pair<double, double> parsePair(const std::string& option, const std::string& v,
                                    const std::string& format, double min_a, double max_a,
                                    double min_b, double max_b);
int64_t parseInteger(const std::string& option, const std::string& v, int64_t min, int64_t max);

/** \brief How a command line ended. */
enum class Parsed { kOk, kHelp, kError };
/** \brief The option loop of every tool: -h / --help prints \a usage to stdout (kHelp); every
 * other option goes to \a option, which reads its value(s) from the reader and throws ArgError
 * for an option it does not know (unknownOption()); then \a check tests the required options
 * (and may throw ArgError). An ArgError is printed as "<tool>: <what>" and the usage on stderr
 * (kError). */
Parsed parseCommandLine(int argc, char** argv, const std::string& tool, const char* usage,
                        const std::function<void(const std::string&, ArgReader&)>& option,
                        const std::function<void()>& check);
/** \brief Throws the ArgError of an option the tool does not take. */
[[noreturn]] void unknownOption(const std::string& option);

/** \brief Creates \a dir with its parents if needed and checks that a file can be written in it
 * (before any work: a replay must not fail after an hour on a read-only folder). */
void ensureWritableDir(const std::string& dir);

}  // namespace args
}  // namespace ispace_mapshare

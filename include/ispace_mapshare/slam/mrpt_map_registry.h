/** \file
 * \brief Guards around MRPT's map-type registry: MRPT silently ignores `<type>_count=N` lines
 * whose type is not registered (e.g. the plugin library was not loaded). These helpers find such
 * lines and load plugin libraries, so that a misconfiguration fails loudly with its name.
 */
#pragma once

#include <stdexcept>
#include <string>
#include <vector>

namespace ispace_mapshare {

/** \brief A requested MRPT map type is not registered, or a plugin failed to load. */
class MapTypeError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/** \brief The map types an ini asks for: every `<name>_count = N` (N > 0) of \a section. */
std::vector<std::string> requestedMapTypes(const std::string& ini_file,
                                           const std::string& section = "MappingApplication");

/** \brief Whether MRPT's registry knows a map type name (short or full class name). */
bool isMapTypeRegistered(const std::string& name);

/** \brief All registered map type names (for error messages and `--list-map-types`). */
std::vector<std::string> registeredMapTypes();

/** \brief Throws MapTypeError naming the first requested but unregistered type, the ini and the
 * library that provides ispace_mapshare's types. */
void checkRequestedMapTypes(const std::string& ini_file,
                            const std::string& section = "MappingApplication");

/** \brief dlopen()s an MRPT plugin library (mrpt::system::loadPluginModule). Throws MapTypeError
 * with the loader's message on failure. */
void loadMrptPlugin(const std::string& library_path);

/** \brief Path of the ispace_mapshare MRPT plugin as built (devel space) — compile-time default. */
std::string defaultPluginPath();

}  // namespace ispace_mapshare

#pragma once
// Small helpers shared by the GoogleTest files.

#include <primap/status.hpp>
#include <string>

namespace primap_test {

/// Runs `f` and returns the message of the primap::invalid_argument it throws, or a marker when
/// it throws something else or nothing (so a missing validation shows up in the assertion text).
template <typename F>
std::string message_of(F&& f) {
  try {
    f();
  } catch (const primap::invalid_argument& e) {
    return e.what();
  } catch (...) {
    return "<other exception>";
  }
  return "<no exception>";
}

}  // namespace primap_test

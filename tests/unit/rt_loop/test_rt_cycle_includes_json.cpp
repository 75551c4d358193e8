// The other half of test_rt_cycle_includes.cpp: with the support code's JSON header included,
// the guard the check looks for is defined (so the check can fail).

#include "primap_support/json.hpp"

bool json_header_seen_by_json_tu() {
#if defined(INCLUDE_NLOHMANN_JSON_HPP_) && defined(NLOHMANN_JSON_VERSION_MAJOR)
  return true;
#else
  return false;
#endif
}

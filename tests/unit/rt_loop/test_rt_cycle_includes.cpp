// The real-time cycle's translation units compile no JSON (issue 17; src/rt_loop/loop_stats.hpp):
// every header rt_cycle.cpp includes, included here, must leave nlohmann/json's include guard
// undefined. (No daemon header carries using-directives since daemon_namespaces.hpp went; issue
// 17.) The detector's own check is in test_rt_cycle_includes_json.cpp, where the JSON header is
// included and the guard must be defined.

#include <gtest/gtest.h>

#include "rt_cycle.hpp"
#include "rt_policy.hpp"
#include "rt_thread.hpp"
#include "rules/amplifier_liveness.hpp"
#include "rules/hold_output.hpp"
#include "rules/mode_decision.hpp"
#include "rules/strut_reconfiguration.hpp"
#include "rules/telemetry.hpp"
#include "rules/timing_fallback.hpp"

bool json_header_seen_by_json_tu();  // test_rt_cycle_includes_json.cpp

namespace {

TEST(RtCycleIncludes, NoJsonAndNoUsingDirectivesInTheRealTimeCycleHeaders) {
#if defined(INCLUDE_NLOHMANN_JSON_HPP_) || defined(NLOHMANN_JSON_VERSION_MAJOR)
  ADD_FAILURE() << "rt_cycle's headers include nlohmann/json (keep LoopStats in loop_stats.hpp)";
#endif
  // The detector works: in a TU that includes the JSON header, the macros are defined.
  EXPECT_TRUE(json_header_seen_by_json_tu());
}

}  // namespace

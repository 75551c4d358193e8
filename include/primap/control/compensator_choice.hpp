#pragma once
/// \file compensator_choice.hpp
/// The pointing-loop designs a program chooses by name: `--compensator` of primap-rt-loop and
/// primap-experiment, the `compensator` key of their configuration and JSON (docs/rt-loop.md,
/// docs/experiment.md). "default" is the default design at the loop rate, "low-rate" the design
/// for 100 .. 500 Hz (control/design.hpp, pointing_loop_design_of()). A program parses the name
/// once, at configuration, keeps the name for what it prints and decides on the enum.

#include <array>
#include <string>
#include <vector>

#include "primap/status.hpp"

namespace primap {

enum class CompensatorChoice { standard, low_rate };

constexpr std::array<CompensatorChoice, 2> kCompensatorChoices{CompensatorChoice::standard,
                                                               CompensatorChoice::low_rate};

/// The choice's name: "default" or "low-rate".
constexpr const char* to_string(CompensatorChoice c) noexcept {
  switch (c) {
    case CompensatorChoice::standard:
      return "default";
    case CompensatorChoice::low_rate:
      return "low-rate";
  }
  return "?";
}

/// The names in kCompensatorChoices' order, for a program's `--compensator` validator and help.
inline std::vector<std::string> compensator_choice_names() {
  std::vector<std::string> names;
  for (const CompensatorChoice c : kCompensatorChoices) names.emplace_back(to_string(c));
  return names;
}

/// The choice named `name` (one of kCompensatorChoices' names, case-sensitive). Throws
/// primap::invalid_argument "compensator 'NAME': unknown; allowed: default, low-rate" otherwise.
inline CompensatorChoice compensator_choice_from_name(const std::string& name) {
  std::string allowed;
  for (const CompensatorChoice c : kCompensatorChoices) {
    if (name == to_string(c)) return c;
    allowed += (allowed.empty() ? "" : ", ") + std::string(to_string(c));
  }
  throw invalid_argument("compensator '" + name + "': unknown; allowed: " + allowed);
}

}  // namespace primap

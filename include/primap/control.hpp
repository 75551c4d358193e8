#pragma once
/// \file control.hpp
/// Umbrella header of the control layer: discrete compensators and their design, command
/// generators, the pointing controller of one cycle, the choice of compensator design, the loop
/// design and its analysis, the experiment's weightings (docs/control.md). Never includes sim/.

#include "primap/control/command.hpp"
#include "primap/control/compensator.hpp"
#include "primap/control/compensator_choice.hpp"
#include "primap/control/compensator_design.hpp"
#include "primap/control/controller.hpp"
#include "primap/control/design.hpp"
#include "primap/control/experiment_weights.hpp"
#include "primap/control/loop_analysis.hpp"
#include "primap/control/thermal_weights.hpp"

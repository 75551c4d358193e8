#pragma once
/// \file design.hpp
/// The pointing loops' design and its analysis (umbrella): loop_design.hpp (the default and the
/// low-rate design, the delay-tolerant one, design_pointing_loop(); its file comment describes the
/// loop and both designs) and loop_analysis.hpp (margins, closed-loop poles,
/// analyze_pointing_loop()).

#include "primap/control/loop_analysis.hpp"
#include "primap/control/loop_design.hpp"

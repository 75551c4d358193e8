#pragma once
/// \file primap.hpp
/// Umbrella header: the prioritized velocity and force mappings (Problems 2.1 and 2.6 of
/// Yi, O'Brien et al., "Prioritized manipulation"; see theorems.md).

#include "primap/force_mapping.hpp"
#include "primap/mapping_common.hpp"
#include "primap/status.hpp"
#include "primap/velocity_mapping.hpp"

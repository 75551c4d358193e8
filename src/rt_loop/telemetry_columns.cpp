/// \file telemetry_columns.cpp
/// The CSV log's column table (telemetry_columns.hpp).

#include "telemetry_columns.hpp"

#include <cstdio>

namespace primap {
namespace daemon {
namespace {

using msg::RtTelemetry;
using F = ColumnFormat;

// One line per column; a capture-less lambda converts to the table's function pointer.
#define PRIMAP_INT_COLUMN(NAME, EXPR)                                                             \
  TelemetryColumn {                                                                               \
    NAME, F::integer, [](const RtTelemetry& t) noexcept -> std::int64_t { return EXPR; }, nullptr \
  }
#define PRIMAP_REAL_COLUMN(NAME, FORMAT, EXPR)                                          \
  TelemetryColumn {                                                                     \
    NAME, FORMAT, nullptr, [](const RtTelemetry& t) noexcept -> double { return EXPR; } \
  }

constexpr std::array<TelemetryColumn, kTelemetryColumnCount> kColumns{{
    PRIMAP_INT_COLUMN("utime_us", t.utime_us),
    PRIMAP_INT_COLUMN("cycle", t.cycle),
    PRIMAP_INT_COLUMN("flags", t.flags),
    PRIMAP_INT_COLUMN("psd_seq", t.psd_seq),
    PRIMAP_INT_COLUMN("command_seq", t.command_seq),
    PRIMAP_REAL_COLUMN("alpha_rad", F::angle, t.alpha),
    PRIMAP_REAL_COLUMN("beta_rad", F::angle, t.beta),
    PRIMAP_REAL_COLUMN("alpha_d_rad", F::angle, t.alpha_d),
    PRIMAP_REAL_COLUMN("beta_d_rad", F::angle, t.beta_d),
    PRIMAP_INT_COLUMN("dac1", t.dac[0]),
    PRIMAP_INT_COLUMN("dac2", t.dac[1]),
    PRIMAP_INT_COLUMN("dac3", t.dac[2]),
    PRIMAP_INT_COLUMN("dac4", t.dac[3]),
    PRIMAP_INT_COLUMN("dac5", t.dac[4]),
    PRIMAP_INT_COLUMN("dac6", t.dac[5]),
    PRIMAP_INT_COLUMN("wake_latency_ns", t.wake_latency_last_ns),
    PRIMAP_INT_COLUMN("cycle_ns", t.cycle_last_ns),
    PRIMAP_INT_COLUMN("overruns", t.overruns),
    PRIMAP_INT_COLUMN("stale_samples", t.stale_samples),
    PRIMAP_INT_COLUMN("invalid_samples", t.invalid_samples),
    PRIMAP_INT_COLUMN("write_errors", t.write_errors),
    PRIMAP_INT_COLUMN("mode", t.mode),
    PRIMAP_INT_COLUMN("locked_struts", t.locked_struts),
    PRIMAP_INT_COLUMN("reconfigurations", t.reconfigurations),
    PRIMAP_INT_COLUMN("weight_swaps", t.weight_swaps),
    PRIMAP_REAL_COLUMN("w1", F::weight, t.weights[0]),
    PRIMAP_REAL_COLUMN("w2", F::weight, t.weights[1]),
    PRIMAP_REAL_COLUMN("w3", F::weight, t.weights[2]),
    PRIMAP_REAL_COLUMN("w4", F::weight, t.weights[3]),
    PRIMAP_REAL_COLUMN("w5", F::weight, t.weights[4]),
    PRIMAP_REAL_COLUMN("w6", F::weight, t.weights[5]),
    PRIMAP_REAL_COLUMN("temp1_c", F::temperature, t.strut_temperature_c[0]),
    PRIMAP_REAL_COLUMN("temp2_c", F::temperature, t.strut_temperature_c[1]),
    PRIMAP_REAL_COLUMN("temp3_c", F::temperature, t.strut_temperature_c[2]),
    PRIMAP_REAL_COLUMN("temp4_c", F::temperature, t.strut_temperature_c[3]),
    PRIMAP_REAL_COLUMN("temp5_c", F::temperature, t.strut_temperature_c[4]),
    PRIMAP_REAL_COLUMN("temp6_c", F::temperature, t.strut_temperature_c[5]),
}};

// kTelemetryColumnCount above the table's lines leaves null columns at its end.
static_assert(kColumns.back().name != nullptr, "kTelemetryColumnCount exceeds the table");

#undef PRIMAP_INT_COLUMN
#undef PRIMAP_REAL_COLUMN

}  // namespace

const std::array<TelemetryColumn, kTelemetryColumnCount>& telemetry_columns() noexcept {
  return kColumns;
}

std::string telemetry_csv_header() {
  std::string h;
  for (const TelemetryColumn& c : kColumns) {
    if (!h.empty()) h += ',';
    h += c.name;
  }
  h += '\n';
  return h;
}

std::size_t format_telemetry_row(const msg::RtTelemetry& t, char* out,
                                 std::size_t capacity) noexcept {
  std::size_t n = 0;
  for (std::size_t i = 0; i < kColumns.size(); ++i) {
    const TelemetryColumn& c = kColumns[i];
    const char* sep = i + 1 < kColumns.size() ? "," : "\n";
    int w = -1;
    switch (c.format) {
      case F::integer:
        w = std::snprintf(out + n, capacity - n, "%lld%s", static_cast<long long>(c.as_integer(t)),
                          sep);
        break;
      case F::angle:
        w = std::snprintf(out + n, capacity - n, "%.9g%s", c.as_real(t), sep);
        break;
      case F::weight:
        w = std::snprintf(out + n, capacity - n, "%.6g%s", c.as_real(t), sep);
        break;
      case F::temperature:
        w = std::snprintf(out + n, capacity - n, "%.2f%s", c.as_real(t), sep);
        break;
    }
    if (w < 0 || static_cast<std::size_t>(w) >= capacity - n) return 0;
    n += static_cast<std::size_t>(w);
  }
  return n;
}

}  // namespace daemon
}  // namespace primap

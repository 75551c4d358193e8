#pragma once
/// \file telemetry_columns.hpp
/// The columns of the daemon's CSV log (`--log-file`; docs/rt-loop.md, "Telemetry"): one table
/// gives the header and every row, so the two cannot disagree. A column is a name, a number
/// format and the field of msg::RtTelemetry it shows. A new column is one line of the table
/// (telemetry_columns.cpp); scripts read the columns by name.

#include <array>
#include <cstddef>
#include <cstdint>
#include <string>

#include "primap_msg/messages.hpp"

namespace primap {
namespace daemon {

/// How a column's value is printed (printf conversions, kept from the log's first version).
enum class ColumnFormat : std::uint8_t {
  integer,      ///< %lld
  angle,        ///< %.9g [rad]
  weight,       ///< %.6g
  temperature,  ///< %.2f [C]
};

/// One CSV column: its header name, its format and its value in a record. `integer` columns
/// read `as_integer`, the others `as_real` (the other pointer is null).
struct TelemetryColumn {
  const char* name;
  ColumnFormat format;
  std::int64_t (*as_integer)(const msg::RtTelemetry&) noexcept;
  double (*as_real)(const msg::RtTelemetry&) noexcept;
};

/// The table's length (a longer table does not compile, a shorter one fails a static_assert).
inline constexpr std::size_t kTelemetryColumnCount = 37;

/// The table, in column order.
const std::array<TelemetryColumn, kTelemetryColumnCount>& telemetry_columns() noexcept;

/// The CSV header: the names joined by ',', ending with '\n'.
std::string telemetry_csv_header();

/// Longest row format_telemetry_row writes (with its '\n' and terminating NUL) [bytes].
inline constexpr std::size_t kTelemetryRowCapacity = 2048;

/// Formats record `t` as one CSV row ending with '\n' into `out` (`capacity` bytes, NUL
/// terminated). \return the row's length without the NUL, or 0 (and `out` unspecified) if it
/// does not fit. noexcept, no allocation (snprintf into `out`).
std::size_t format_telemetry_row(const msg::RtTelemetry& t, char* out,
                                 std::size_t capacity) noexcept;

}  // namespace daemon
}  // namespace primap

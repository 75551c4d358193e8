// The CSV log's column table (src/rt_loop/telemetry_columns.hpp): the header and the row come
// from one table, so they have the same columns in the same order; a row parses back into the
// record's fields; and both are byte for byte what the daemon wrote before the table existed
// (the reference below is that code's header literal and printf formats, kept here verbatim).

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <sstream>
#include <string>
#include <vector>

#include "telemetry_columns.hpp"

namespace {

using primap::daemon::ColumnFormat;
using primap::daemon::format_telemetry_row;
using primap::daemon::kTelemetryColumnCount;
using primap::daemon::kTelemetryRowCapacity;
using primap::daemon::telemetry_columns;
using primap::daemon::telemetry_csv_header;
using primap::msg::RtTelemetry;

std::vector<std::string> split_line(const std::string& line) {
  EXPECT_FALSE(line.empty());
  EXPECT_EQ(line.back(), '\n');
  std::vector<std::string> out;
  std::stringstream ss(line.substr(0, line.size() - 1));
  std::string cell;
  while (std::getline(ss, cell, ',')) out.push_back(cell);
  return out;
}

/// A record whose every logged field differs from the others and from its default.
RtTelemetry distinct_record() {
  RtTelemetry t{};
  t.utime_us = 1234567890123;
  t.cycle = 987654;
  t.flags = 0x15;
  t.psd_seq = 4242;
  t.command_seq = -1;
  t.alpha = 1.234567891e-4;
  t.beta = -9.87654321e-5;
  t.alpha_d = 3.3e-6;
  t.beta_d = -0.000123456789;
  for (int i = 0; i < 6; ++i) t.dac[i] = static_cast<std::int16_t>(-32767 + 10000 * i);
  t.wake_latency_last_ns = 15321;
  t.cycle_last_ns = 40211;
  t.overruns = 3;
  t.stale_samples = 17;
  t.invalid_samples = 5;
  t.write_errors = 101;
  t.mode = 2;
  t.locked_struts = 0x24;
  t.reconfigurations = 2;
  t.weight_swaps = 9;
  for (int i = 0; i < 6; ++i) t.weights[i] = 1.0 + 0.1234567 * i;
  for (int i = 0; i < 6; ++i) t.strut_temperature_c[i] = 25.0 + 7.777 * i;
  t.strut_temperature_c[4] = std::numeric_limits<double>::quiet_NaN();  // none reported yet
  return t;
}

std::string row_of(const RtTelemetry& t) {
  char buf[kTelemetryRowCapacity];
  const std::size_t n = format_telemetry_row(t, buf, sizeof buf);
  EXPECT_GT(n, 0u);
  return std::string(buf, n);
}

/// The header and row the daemon wrote before the table (primap_rt_loop.cpp, two fprintf calls).
const char* const kReferenceHeader =
    "utime_us,cycle,flags,psd_seq,command_seq,alpha_rad,beta_rad,alpha_d_rad,beta_d_rad,"
    "dac1,dac2,dac3,dac4,dac5,dac6,wake_latency_ns,cycle_ns,overruns,stale_samples,"
    "invalid_samples,write_errors,mode,locked_struts,reconfigurations,weight_swaps,w1,w2,w3,"
    "w4,w5,w6,"
    "temp1_c,temp2_c,temp3_c,temp4_c,temp5_c,temp6_c\n";

std::string reference_row(const RtTelemetry& t) {
  char a[1024];
  char b[1024];
  std::snprintf(
      a, sizeof a,
      "%lld,%lld,%d,%lld,%lld,%.9g,%.9g,%.9g,%.9g,%d,%d,%d,%d,%d,%d,%lld,%lld,%lld,%lld,%lld,"
      "%lld,%d,%d,%lld",
      static_cast<long long>(t.utime_us), static_cast<long long>(t.cycle), t.flags,
      static_cast<long long>(t.psd_seq), static_cast<long long>(t.command_seq), t.alpha, t.beta,
      t.alpha_d, t.beta_d, t.dac[0], t.dac[1], t.dac[2], t.dac[3], t.dac[4], t.dac[5],
      static_cast<long long>(t.wake_latency_last_ns), static_cast<long long>(t.cycle_last_ns),
      static_cast<long long>(t.overruns), static_cast<long long>(t.stale_samples),
      static_cast<long long>(t.invalid_samples), static_cast<long long>(t.write_errors), t.mode,
      t.locked_struts, static_cast<long long>(t.reconfigurations));
  std::snprintf(b, sizeof b, ",%lld,%.6g,%.6g,%.6g,%.6g,%.6g,%.6g,%.2f,%.2f,%.2f,%.2f,%.2f,%.2f\n",
                static_cast<long long>(t.weight_swaps), t.weights[0], t.weights[1], t.weights[2],
                t.weights[3], t.weights[4], t.weights[5], t.strut_temperature_c[0],
                t.strut_temperature_c[1], t.strut_temperature_c[2], t.strut_temperature_c[3],
                t.strut_temperature_c[4], t.strut_temperature_c[5]);
  return std::string(a) + b;
}

TEST(TelemetryColumns, HeaderAndRowHaveTheSameColumnsInOrder) {
  const std::vector<std::string> names = split_line(telemetry_csv_header());
  const std::vector<std::string> cells = split_line(row_of(distinct_record()));
  ASSERT_EQ(names.size(), kTelemetryColumnCount);
  ASSERT_EQ(cells.size(), kTelemetryColumnCount);
  for (std::size_t i = 0; i < kTelemetryColumnCount; ++i) {
    EXPECT_EQ(names[i], telemetry_columns()[i].name) << "column " << i;
    const bool integer = telemetry_columns()[i].format == ColumnFormat::integer;
    EXPECT_EQ(telemetry_columns()[i].as_integer != nullptr, integer) << names[i];
    EXPECT_EQ(telemetry_columns()[i].as_real != nullptr, !integer) << names[i];
  }
}

TEST(TelemetryColumns, SameBytesAsTheLogBeforeTheTable) {
  EXPECT_EQ(telemetry_csv_header(), kReferenceHeader);
  RtTelemetry t = distinct_record();
  EXPECT_EQ(row_of(t), reference_row(t));
  const RtTelemetry zero{};
  EXPECT_EQ(row_of(zero), reference_row(zero));
  t.alpha = -std::numeric_limits<double>::infinity();
  t.dac[3] = -32768;
  t.psd_seq = std::numeric_limits<std::int64_t>::min();
  EXPECT_EQ(row_of(t), reference_row(t));
}

TEST(TelemetryColumns, ARowParsesBackIntoTheRecord) {
  const RtTelemetry t = distinct_record();
  const std::vector<std::string> names = split_line(telemetry_csv_header());
  const std::vector<std::string> cells = split_line(row_of(t));
  ASSERT_EQ(cells.size(), names.size());
  auto cell = [&](const std::string& name) {
    for (std::size_t i = 0; i < names.size(); ++i)
      if (names[i] == name) return cells[i];
    ADD_FAILURE() << "no column " << name;
    return std::string();
  };
  auto integer = [&](const std::string& name) { return std::stoll(cell(name)); };
  auto real = [&](const std::string& name) { return std::strtod(cell(name).c_str(), nullptr); };
  EXPECT_EQ(integer("utime_us"), t.utime_us);
  EXPECT_EQ(integer("cycle"), t.cycle);
  EXPECT_EQ(integer("flags"), t.flags);
  EXPECT_EQ(integer("psd_seq"), t.psd_seq);
  EXPECT_EQ(integer("command_seq"), t.command_seq);
  // %.Pg keeps P significant digits: a relative error of at most 0.5e-(P-1).
  EXPECT_NEAR(real("alpha_rad"), t.alpha, 5e-9 * std::abs(t.alpha));
  EXPECT_NEAR(real("beta_rad"), t.beta, 5e-9 * std::abs(t.beta));
  EXPECT_NEAR(real("alpha_d_rad"), t.alpha_d, 5e-9 * std::abs(t.alpha_d));
  EXPECT_NEAR(real("beta_d_rad"), t.beta_d, 5e-9 * std::abs(t.beta_d));
  for (int i = 0; i < 6; ++i) {
    const std::string s = std::to_string(i + 1);
    EXPECT_EQ(integer("dac" + s), t.dac[i]);
    EXPECT_NEAR(real("w" + s), t.weights[i], 5e-6 * t.weights[i]);  // %.6g
    if (std::isnan(t.strut_temperature_c[i])) {
      EXPECT_TRUE(std::isnan(real("temp" + s + "_c"))) << cell("temp" + s + "_c");
    } else {
      EXPECT_NEAR(real("temp" + s + "_c"), t.strut_temperature_c[i], 0.005 + 1e-12);  // %.2f
    }
  }
  EXPECT_EQ(integer("wake_latency_ns"), t.wake_latency_last_ns);
  EXPECT_EQ(integer("cycle_ns"), t.cycle_last_ns);
  EXPECT_EQ(integer("overruns"), t.overruns);
  EXPECT_EQ(integer("stale_samples"), t.stale_samples);
  EXPECT_EQ(integer("invalid_samples"), t.invalid_samples);
  EXPECT_EQ(integer("write_errors"), t.write_errors);
  EXPECT_EQ(integer("mode"), t.mode);
  EXPECT_EQ(integer("locked_struts"), t.locked_struts);
  EXPECT_EQ(integer("reconfigurations"), t.reconfigurations);
  EXPECT_EQ(integer("weight_swaps"), t.weight_swaps);
}

TEST(TelemetryColumns, ARowThatDoesNotFitIsRefused) {
  const RtTelemetry t = distinct_record();
  const std::string full = row_of(t);
  std::vector<char> buf(full.size() + 1);
  EXPECT_EQ(format_telemetry_row(t, buf.data(), buf.size()), full.size()) << "exactly fits";
  EXPECT_EQ(std::string(buf.data()), full);
  EXPECT_EQ(format_telemetry_row(t, buf.data(), full.size()), 0u) << "no room for the NUL";
  EXPECT_EQ(format_telemetry_row(t, buf.data(), 0), 0u);
}

}  // namespace

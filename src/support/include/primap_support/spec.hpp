#pragma once
/// \file spec.hpp
/// The one parser of the programs' two-part values `A<sep>B`: `--bus socketcan:IFACE|udp:PORT`
/// (kind and address), `--stall-publisher AT_S:FOR_S`, `--inject-write-errors AT_S:FOR_MS`,
/// `--fail-strut I@T`, `--mute-amplifier I@T`. split_spec() cuts the text at the first
/// separator; number_spec_problem() reads both sides as numbers within bounds and names what is
/// wrong in cli.hpp's form, `'VALUE': PROBLEM`, the program putting `--KEY: ` in front:
///     '3': no '@'; allowed: I@T with I in 1 .. 6 and T >= 0 [s]    (no separator)
///     '7@2': allowed: I@T with I in 1 .. 6 and T >= 0 [s]          (a side out of bounds)
/// Configuration-time code: it allocates.

#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <limits>
#include <string>

namespace primap {
namespace support {

/// The two sides of `A<sep>B`.
struct SpecParts {
  std::string first;   ///< before the first separator
  std::string second;  ///< after it (may contain further separators)
};

/// Splits `text` at its first `sep` into `out`; false, and `out` untouched, without one.
inline bool split_spec(const std::string& text, char sep, SpecParts& out) {
  const std::size_t at = text.find(sep);
  if (at == std::string::npos) return false;
  out.first = text.substr(0, at);
  out.second = text.substr(at + 1);
  return true;
}

/// The bounds of one side of a number spec: lo <= x <= hi (lo < x with lo_open); with integer,
/// a decimal integer (strtoll), else a finite number (strtod). The whole side must be the
/// number, and a side may not be empty.
struct SpecBounds {
  double lo = -std::numeric_limits<double>::infinity();
  double hi = std::numeric_limits<double>::infinity();
  bool lo_open = false;
  bool integer = false;
};

/// The two numbers of a spec.
struct NumberSpec {
  double first = 0.0;
  double second = 0.0;
};

namespace spec_detail {
/// `text` as a number within `b`; false if it is not one.
inline bool spec_number(const std::string& text, const SpecBounds& b, double& out) {
  if (text.empty()) return false;
  char* end = nullptr;
  errno = 0;
  double x = 0.0;
  if (b.integer) {
    const long long n = std::strtoll(text.c_str(), &end, 10);
    if (errno == ERANGE) return false;
    x = static_cast<double>(n);
  } else {
    x = std::strtod(text.c_str(), &end);
  }
  if (end == text.c_str() || *end != '\0' || !std::isfinite(x)) return false;
  if ((b.lo_open ? !(x > b.lo) : !(x >= b.lo)) || !(x <= b.hi)) return false;
  out = x;
  return true;
}
}  // namespace spec_detail

/// What is wrong with `text` as `A<sep>B`, A within `a` and B within `b` ("" if nothing; the
/// numbers then go to `*out` if given, which is otherwise untouched). `form` is the value's
/// shape for the message, e.g. "I@T with I in 1 .. 6 and T >= 0 [s]"; see the file comment.
inline std::string number_spec_problem(const std::string& text, char sep, const SpecBounds& a,
                                       const SpecBounds& b, const std::string& form,
                                       NumberSpec* out = nullptr) {
  const std::string quoted = "'" + text + "': ";
  SpecParts parts;
  if (!split_spec(text, sep, parts))
    return quoted + "no '" + std::string(1, sep) + "'; allowed: " + form;
  NumberSpec n;
  if (!spec_detail::spec_number(parts.first, a, n.first) ||
      !spec_detail::spec_number(parts.second, b, n.second)) {
    return quoted + "allowed: " + form;
  }
  if (out != nullptr) *out = n;
  return "";
}

}  // namespace support
}  // namespace primap

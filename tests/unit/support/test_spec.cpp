// Tests of src/support/include/primap_support/spec.hpp, the one parser of the programs' `A:B`
// and `I@T` values: good specs give the numbers written in them, bad ones the message of the
// file comment, exactly, and leave the output untouched. The programs' own messages built on it
// are asserted in test_rt_config (--inject-write-errors, --stall-publisher), test_experiment
// (--fail-strut) and test_bus (the bus spec).

#include <gtest/gtest.h>

#include <string>
#include <vector>

#include "primap_support/spec.hpp"

namespace {

using primap::support::number_spec_problem;
using primap::support::NumberSpec;
using primap::support::SpecBounds;
using primap::support::SpecParts;
using primap::support::split_spec;

const char* const kStrutForm = "I@T with I in 1 .. 6 and T >= 0 [s]";
const char* const kPairForm = "AT_S:FOR_S with AT_S >= 0 [s] and FOR_S in (0, 3600] [s]";

// The bounds of the programs: I@T (primap-hexapod-sim: T unbounded above) and AT_S:FOR_S
// (primap-rt-loop: AT_S >= 0, 0 < FOR_S <= 3600).
const SpecBounds kStrut{1, 6, false, true};
const SpecBounds kAtLeastZero{0.0};
const SpecBounds kDuration{0.0, 3600.0, true};

TEST(SplitSpec, CutsAtTheFirstSeparator) {
  SpecParts p;
  ASSERT_TRUE(split_spec("udp:47000", ':', p));
  EXPECT_EQ(p.first, "udp");
  EXPECT_EQ(p.second, "47000");
  ASSERT_TRUE(split_spec("a:b:c", ':', p));
  EXPECT_EQ(p.first, "a");
  EXPECT_EQ(p.second, "b:c");
  ASSERT_TRUE(split_spec(":", ':', p));
  EXPECT_EQ(p.first, "");
  EXPECT_EQ(p.second, "");
  ASSERT_TRUE(split_spec("3@2.5", '@', p));
  EXPECT_EQ(p.first, "3");
  EXPECT_EQ(p.second, "2.5");
}

TEST(SplitSpec, WithoutTheSeparatorLeavesThePartsUntouched) {
  SpecParts p{"keep", "these"};
  EXPECT_FALSE(split_spec("vcan0", ':', p));
  EXPECT_FALSE(split_spec("", ':', p));
  EXPECT_FALSE(split_spec("3:2", '@', p));
  EXPECT_EQ(p.first, "keep");
  EXPECT_EQ(p.second, "these");
}

TEST(NumberSpec, GoodSpecsGiveTheirNumbers) {
  struct Case {
    const char* text;
    char sep;
    SpecBounds a, b;
    double first, second;
  };
  const std::vector<Case> cases{
      {"3@2", '@', kStrut, kAtLeastZero, 3, 2},
      {"1@0", '@', kStrut, kAtLeastZero, 1, 0},
      {"6@1e6", '@', kStrut, kAtLeastZero, 6, 1e6},
      {"+2@0.25", '@', kStrut, kAtLeastZero, 2, 0.25},
      {"1:5", ':', kAtLeastZero, kDuration, 1, 5},
      {"0:3600", ':', kAtLeastZero, kDuration, 0, 3600},
      {"2.0:50", ':', kAtLeastZero, SpecBounds{0.0, 10000.0, true}, 2, 50},
      {"1.5e1:1e-3", ':', kAtLeastZero, kDuration, 15, 1e-3},
  };
  for (const Case& c : cases) {
    NumberSpec n{-7, -7};
    EXPECT_EQ(number_spec_problem(c.text, c.sep, c.a, c.b, "FORM", &n), "") << c.text;
    EXPECT_EQ(n.first, c.first) << c.text;
    EXPECT_EQ(n.second, c.second) << c.text;
    EXPECT_EQ(number_spec_problem(c.text, c.sep, c.a, c.b, "FORM"), "") << c.text;  // no output
  }
}

TEST(NumberSpec, BadSpecsAreNamedAndLeaveTheOutputUntouched) {
  struct Case {
    const char* text;
    char sep;
    SpecBounds a, b;
    const char* form;
    std::string message;
  };
  const std::string strut_allowed = std::string("allowed: ") + kStrutForm;
  const std::string pair_allowed = std::string("allowed: ") + kPairForm;
  const std::vector<Case> cases{
      // no separator: said so
      {"3", '@', kStrut, kAtLeastZero, kStrutForm, "'3': no '@'; " + strut_allowed},
      {"", '@', kStrut, kAtLeastZero, kStrutForm, "'': no '@'; " + strut_allowed},
      {"3:2", '@', kStrut, kAtLeastZero, kStrutForm, "'3:2': no '@'; " + strut_allowed},
      {"2", ':', kAtLeastZero, kDuration, kPairForm, "'2': no ':'; " + pair_allowed},
      // a side empty, not a number, not an integer, not finite or out of its bounds
      {"7@2", '@', kStrut, kAtLeastZero, kStrutForm, "'7@2': " + strut_allowed},
      {"0@2", '@', kStrut, kAtLeastZero, kStrutForm, "'0@2': " + strut_allowed},
      {"2.5@1", '@', kStrut, kAtLeastZero, kStrutForm, "'2.5@1': " + strut_allowed},
      {"x@1", '@', kStrut, kAtLeastZero, kStrutForm, "'x@1': " + strut_allowed},
      {"@1", '@', kStrut, kAtLeastZero, kStrutForm, "'@1': " + strut_allowed},
      {"3@", '@', kStrut, kAtLeastZero, kStrutForm, "'3@': " + strut_allowed},
      {"3@-1", '@', kStrut, kAtLeastZero, kStrutForm, "'3@-1': " + strut_allowed},
      {"3@2@1", '@', kStrut, kAtLeastZero, kStrutForm, "'3@2@1': " + strut_allowed},
      {"3@inf", '@', kStrut, kAtLeastZero, kStrutForm, "'3@inf': " + strut_allowed},
      {"3@nan", '@', kStrut, kAtLeastZero, kStrutForm, "'3@nan': " + strut_allowed},
      {"99999999999999999999@1", '@', kStrut, kAtLeastZero, kStrutForm,
       "'99999999999999999999@1': " + strut_allowed},
      {"-1:5", ':', kAtLeastZero, kDuration, kPairForm, "'-1:5': " + pair_allowed},
      {"1:0", ':', kAtLeastZero, kDuration, kPairForm, "'1:0': " + pair_allowed},
      {"1:3600.5", ':', kAtLeastZero, kDuration, kPairForm, "'1:3600.5': " + pair_allowed},
      {"1e400:1", ':', kAtLeastZero, kDuration, kPairForm, "'1e400:1': " + pair_allowed},
      {"1:5s", ':', kAtLeastZero, kDuration, kPairForm, "'1:5s': " + pair_allowed},
      {"1:", ':', kAtLeastZero, kDuration, kPairForm, "'1:': " + pair_allowed},
  };
  for (const Case& c : cases) {
    NumberSpec n{-7, -8};
    EXPECT_EQ(number_spec_problem(c.text, c.sep, c.a, c.b, c.form, &n), c.message) << c.text;
    EXPECT_EQ(n.first, -7) << c.text;
    EXPECT_EQ(n.second, -8) << c.text;
  }
}

}  // namespace

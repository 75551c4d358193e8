// Amplifier liveness (src/rt_loop/rules/amplifier_liveness.hpp) on scripted poll/answer
// timelines, each verdict worked out by hand from the rules of its file comment (rt_cycle.hpp,
// "safe" and "Strut failure").

#include <gtest/gtest.h>

#include <cstdint>

#include "rules/amplifier_liveness.hpp"

namespace {

using namespace primap::daemon;
using primap::bus::StrutCommand;

constexpr std::int64_t kMs = 1000000;

/// A frame with sequence `seq` polling the amplifiers of `mask`.
StrutCommand poll(std::uint8_t mask, std::uint16_t seq) {
  StrutCommand f{};
  f.sequence = seq;
  f.status_request = mask;
  return f;
}

/// Every amplifier reported at `rx_ns`, applied sequence `seq`.
CycleInput all_report(std::int64_t rx_ns, std::uint16_t seq) {
  CycleInput in;
  for (auto& r : in.status_rx_ns) r = rx_ns;
  for (auto& q : in.status_sequence) q = seq;
  return in;
}

AmplifierLiveness make(bool classic = false, int polls = 2) {
  return AmplifierLiveness(1 * kMs, 10 * kMs, polls, classic);
}

TEST(RuleAmplifierLiveness, AnAmplifierThatNeverReportedIsIndividuallySilent) {
  AmplifierLiveness l = make();
  CycleInput in;  // status_rx_ns all -1
  in.status_rx_ns[2] = 5 * kMs;
  const LivenessMasks m = l.judge(in, 0, 6 * kMs);
  EXPECT_EQ(m.never, 0b111011);
  const LivenessVerdict v = l.classify(m, 0x3F);
  EXPECT_TRUE(v.silent);
  EXPECT_TRUE(v.individually_silent);
  EXPECT_FALSE(v.all_silent);
  // Locked struts are not judged.
  AmplifierLiveness l2 = make();
  EXPECT_EQ(l2.judge(in, 0b111011, 6 * kMs).never, 0);
}

TEST(RuleAmplifierLiveness, AnAnswerClosesThePollAndSilenceNeedsTheFullTime) {
  AmplifierLiveness l = make();
  l.open_polls(poll(0b000001, 5), 0);
  EXPECT_EQ(l.pending_since(0), 0);
  EXPECT_EQ(l.pending_since(1), -1);
  // 1 ms unanswered is not yet silent (> amplifier_silence_ns is).
  LivenessMasks m = l.judge(all_report(-1 + 1, 4), 0, 1 * kMs);
  EXPECT_EQ(m.unanswered, 0);
  m = l.judge(all_report(1 * kMs, 4), 0, 1 * kMs + 1);
  EXPECT_EQ(m.unanswered, 0b000001);
  // The answer (sequence 5 or later) closes the poll.
  m = l.judge(all_report(1 * kMs, 6), 0, 2 * kMs);
  EXPECT_EQ(m.unanswered, 0);
  EXPECT_EQ(l.pending_since(0), -1);
}

TEST(RuleAmplifierLiveness, SilentWhileTheOthersAnsweredIsGoneThenConfirmedAfterTheLockTime) {
  AmplifierLiveness l = make();
  l.open_polls(poll(0b111111, 5), 0);
  CycleInput in = all_report(1 * kMs, 5);
  in.status_sequence[3] = 4;  // amplifier 3 did not apply the polled command
  LivenessMasks m = l.judge(in, 0, 2 * kMs);
  EXPECT_EQ(m.unanswered, 0b001000);
  EXPECT_EQ(m.gone, 0b001000);
  EXPECT_EQ(m.gone_persisting, 0);  // first cycle gone
  LivenessVerdict v = l.classify(m, 0x3F);
  EXPECT_TRUE(v.individually_silent);
  EXPECT_FALSE(v.all_silent);
  m = l.judge(in, 0, 2 * kMs + 500000);
  EXPECT_EQ(m.gone_persisting, 0b001000);
  EXPECT_EQ(m.gone_confirmed, 0);
  m = l.judge(in, 0, 12 * kMs - 1);  // gone since 2 ms: 10 ms less 1 ns
  EXPECT_EQ(m.gone_confirmed, 0);
  m = l.judge(in, 0, 12 * kMs);
  EXPECT_EQ(m.gone_confirmed, 0b001000);
  // Locking it forgets it.
  l.forget(0b001000);
  EXPECT_EQ(l.pending_since(3), -1);
  m = l.judge(in, 0b001000, 13 * kMs);
  EXPECT_EQ(m.unanswered | m.gone, 0);
}

TEST(RuleAmplifierLiveness, AllSilentTogetherRidesThroughAndTheBurstAfterNeedsTwoCycles) {
  AmplifierLiveness l = make();
  l.open_polls(poll(0b111111, 5), 0);
  LivenessMasks m = l.judge(all_report(0, 4), 0, 2 * kMs);  // nobody answered
  EXPECT_EQ(m.unanswered, 0x3F);
  EXPECT_EQ(m.gone, 0);
  LivenessVerdict v = l.classify(m, 0x3F);
  EXPECT_TRUE(v.silent);
  EXPECT_TRUE(v.all_silent);
  // The burst of answers, split by the cycle boundary: amplifier 0 is read a cycle later.
  CycleInput in = all_report(2 * kMs, 5);
  in.status_sequence[0] = 4;
  m = l.judge(in, 0, 2 * kMs + 500000);
  EXPECT_EQ(m.gone, 0b000001);
  v = l.classify(m, 0x3F);
  EXPECT_FALSE(v.individually_silent);  // right after all were silent: not yet
  EXPECT_TRUE(v.all_silent);
  m = l.judge(in, 0, 3 * kMs);  // still gone in the next cycle: now it is
  v = l.classify(m, 0x3F);
  EXPECT_TRUE(v.individually_silent);
  EXPECT_FALSE(v.all_silent);
}

TEST(RuleAmplifierLiveness, AFaultedStatusAfterThePollIsItsAnswer) {
  AmplifierLiveness l = make();
  l.open_polls(poll(0b000010, 9), 1 * kMs);
  CycleInput in = all_report(2 * kMs, 3);  // a faulted amplifier takes no sequence
  in.amplifier_faults = std::uint64_t{primap::bus::kFaultOvercurrent} << 8;  // amplifier 1
  (void)l.judge(in, 0, 3 * kMs);
  EXPECT_EQ(l.pending_since(1), -1);
  // A fault reported before the poll is no answer to it.
  AmplifierLiveness l2 = make();
  l2.open_polls(poll(0b000010, 9), 1 * kMs);
  in = all_report(1 * kMs - 1, 3);
  in.amplifier_faults = std::uint64_t{primap::bus::kFaultOvercurrent} << 8;
  (void)l2.judge(in, 0, 3 * kMs);
  EXPECT_EQ(l2.pending_since(1), 1 * kMs);
}

TEST(RuleAmplifierLiveness, ClassicSequencesCompareTheLowEightBits) {
  AmplifierLiveness classic = make(true);
  AmplifierLiveness full = make(false);
  classic.open_polls(poll(0b000001, 0x0100), 0);
  full.open_polls(poll(0b000001, 0x0100), 0);
  const CycleInput in = all_report(1 * kMs, 0x0000);  // the classic pair reports 0x00
  (void)classic.judge(in, 0, 2 * kMs);
  (void)full.judge(in, 0, 2 * kMs);
  EXPECT_EQ(classic.pending_since(0), -1);
  EXPECT_EQ(full.pending_since(0), 0);  // 0x0000 is before 0x0100 in 16 bits
  // Serial arithmetic across the wrap: 0x0002 is after 0xFFFE.
  EXPECT_TRUE(sequence_at_least(0x0002, 0xFFFE, 16));
  EXPECT_FALSE(sequence_at_least(0xFFFE, 0x0002, 16));
  EXPECT_TRUE(sequence_at_least(0x01, 0xFE, 8));
}

TEST(RuleAmplifierLiveness, AFrameThatNeverReachedTheBusOwesNoAnswer) {
  AmplifierLiveness l = make();
  l.open_polls(poll(0b000001, 1), 0);  // reached the bus
  l.open_polls(poll(0b000011, 2), 1);  // amplifier 0 still owes the first: only 1 opened
  EXPECT_EQ(l.pending_since(0), 0);
  EXPECT_EQ(l.pending_since(1), 1);
  l.cancel_opened_polls();  // the second frame's write failed
  EXPECT_EQ(l.pending_since(0), 0);
  EXPECT_EQ(l.pending_since(1), -1);
}

TEST(RuleAmplifierLiveness, WithoutPollingNobodyIsJudged) {
  AmplifierLiveness l = make(false, 0);
  CycleInput in;  // nobody ever reported
  const LivenessMasks m = l.judge(in, 0, 5 * kMs);
  EXPECT_EQ(m.never | m.unanswered | m.gone, 0);
  EXPECT_FALSE(l.classify(m, 0x3F).silent);
}

}  // namespace

// map() and set_weights() (and set_jacobian()) allocate nothing. Two independent guards:
//  1. Eigen's own: EIGEN_RUNTIME_NO_MALLOC + set_is_malloc_allowed(false) asserts on any heap
//     allocation Eigen makes;
//  2. a process-wide counter of operator new / malloc / calloc / realloc (alloc_guard.hpp),
//     which also sees allocations outside Eigen.
// Each guard is first shown to fire on a deliberate allocation, so a silent guard cannot pass.

#undef NDEBUG  // eigen_assert must be live for EIGEN_RUNTIME_NO_MALLOC to fire
#define EIGEN_RUNTIME_NO_MALLOC
#include <gtest/gtest.h>

#include <primap/primap.hpp>
#include <random>

#include "alloc_guard.hpp"
#include "mapping_reference.hpp"

namespace {

using Mat6 = Eigen::Matrix<double, 6, 6>;
using Mat4 = Eigen::Matrix<double, 4, 4>;
using Vec6 = Eigen::Matrix<double, 6, 1>;
using Vec4 = Eigen::Matrix<double, 4, 1>;

TEST(NoMallocGuard, EigenGuardFiresOnDeliberateAllocation) {
  EXPECT_DEATH(
      {
        Eigen::internal::set_is_malloc_allowed(false);
        Eigen::MatrixXd m(8, 8);  // heap allocation
        m.setZero();
      },
      "is_malloc_allowed");
}

TEST(NoMallocGuard, CounterSeesDeliberateAllocations) {
  PRIMAP_SKIP_WITHOUT_ALLOC_GUARD();
  long n_new = 0, n_malloc = 0;
  {
    primap_test::AllocationCounter c;
    auto* p = new double[16];
    n_new = c.count();
    delete[] p;
  }
  {
    primap_test::AllocationCounter c;
    void* p = std::malloc(64);
    n_malloc = c.count();
    std::free(p);
  }
  EXPECT_GE(n_new, 1);
  EXPECT_GE(n_malloc, 1);
}

template <int N, int M1, int M2, typename Scalar>
void check_no_allocation(std::uint64_t seed) {
  using VM = primap::VelocityMapping<N, M1, M2, Scalar>;
  using FM = primap::ForceMapping<N, M1, M2, Scalar>;
  std::mt19937_64 rng(seed);
  const auto J = primap_test::random_conditioned(rng, M1 + M2, N, 0.5, 2.0).cast<Scalar>().eval();
  const auto J2 = primap_test::random_conditioned(rng, M1 + M2, N, 0.5, 2.0).cast<Scalar>().eval();
  const typename VM::JointWeight W1 = primap_test::random_weight(rng, N, false).cast<Scalar>();
  const typename VM::SecondaryWeight W2 = primap_test::random_weight(rng, M2, false).cast<Scalar>();
  VM vm(J, W1, W2);
  FM fm(J, W1, W2);
  const typename VM::MajorVector vmd = VM::MajorVector::Ones();
  const typename VM::SecondaryVector vsd = VM::SecondaryVector::Ones();
  const typename VM::JointVector qd = VM::JointVector::Ones();
  typename VM::JointVector out;

  Eigen::internal::set_is_malloc_allowed(false);
  long count = 0;
  {
    primap_test::AllocationCounter c;
    for (int rep = 0; rep < 3; ++rep) {
      out = vm.map(vmd, vsd, qd);
      (void)vm.try_map(vmd, vsd, qd, out);
      out = fm.map(vmd, vsd, qd);
      // Every weight case, and a failing call (must not allocate for its message either).
      EXPECT_EQ(vm.set_weights(W1, W2), primap::Status::ok);
      EXPECT_EQ(vm.set_weights(W1, VM::SecondaryWeight::Zero()), primap::Status::ok);
      EXPECT_EQ(vm.set_weights(VM::JointWeight::Zero(), W2), primap::Status::ok);
      EXPECT_EQ(vm.set_weights(VM::JointWeight::Zero(), VM::SecondaryWeight::Zero()),
                primap::Status::all_weights_zero);
      EXPECT_EQ(vm.set_jacobian(J2), primap::Status::ok);
      EXPECT_EQ(vm.set_jacobian(J), primap::Status::ok);
      EXPECT_EQ(fm.set_weights(W1, W2), primap::Status::ok);
      EXPECT_EQ(fm.set_weights(W1, FM::SecondaryWeight::Zero()), primap::Status::ok);
      EXPECT_EQ(fm.set_weights(FM::JointWeight::Zero(), W2), primap::Status::ok);
      EXPECT_EQ(fm.set_jacobian(J2), primap::Status::ok);
    }
    count = c.count();
  }
  Eigen::internal::set_is_malloc_allowed(true);
  EXPECT_TRUE(out.allFinite());
  PRIMAP_SKIP_WITHOUT_ALLOC_GUARD();  // Eigen's own guard (above) did run
  EXPECT_EQ(count, 0) << "allocations during map/set_weights for N=" << N << " M1=" << M1
                      << " M2=" << M2;
}

TEST(NoMalloc, MapAndSetWeightsDouble624) {
  check_no_allocation<6, 2, 4, double>(1);
}
TEST(NoMalloc, MapAndSetWeightsFloat624) {
  check_no_allocation<6, 2, 4, float>(2);
}
TEST(NoMalloc, MapAndSetWeightsDouble821) {
  check_no_allocation<8, 2, 1, double>(3);
}
TEST(NoMalloc, MapAndSetWeightsDouble312) {
  check_no_allocation<3, 1, 2, double>(4);
}

}  // namespace

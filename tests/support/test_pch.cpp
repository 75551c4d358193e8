// The one source of primap_test_pch, the target whose precompiled header every test program
// reuses (tests/CMakeLists.txt, docs/verification.md "Build time"). CMake builds the PCH for this
// TU; the library itself is never linked.
namespace primap_test {
int test_pch_anchor() {
  return 0;
}
}  // namespace primap_test

// Minimal assertions for the C++ unit tests (ctest runs each test_*.cpp as one executable).
#pragma once

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <string>

namespace mbcd_test {

inline int& failures() {
  static int n = 0;
  return n;
}

inline void check(bool ok, const char* expr, const char* file, int line, const std::string& msg = "") {
  if (!ok) {
    std::fprintf(stderr, "%s:%d: CHECK failed: %s %s\n", file, line, expr, msg.c_str());
    ++failures();
  }
}

inline int finish(const char* name) {
  if (failures()) {
    std::fprintf(stderr, "%s: %d check(s) failed\n", name, failures());
    return EXIT_FAILURE;
  }
  std::printf("%s: all checks passed\n", name);
  return EXIT_SUCCESS;
}

}  // namespace mbcd_test

#define CHECK(expr) ::mbcd_test::check(static_cast<bool>(expr), #expr, __FILE__, __LINE__)
#define CHECK_NEAR(a, b, tol)                                                                      \
  ::mbcd_test::check(std::abs((a) - (b)) <= (tol), #a " ~ " #b, __FILE__, __LINE__,               \
                     "(" + std::to_string(a) + " vs " + std::to_string(b) + ", tol " + std::to_string(tol) + ")")
// CHECK_THROWS(statement, exception type): the statement throws that exception (e.g. a config
// refused at setup)
#define CHECK_THROWS(stmt, exc)                                          \
  do {                                                                   \
    bool threw_ = false;                                                 \
    try {                                                                \
      stmt;                                                              \
    } catch (const exc&) {                                               \
      threw_ = true;                                                     \
    }                                                                    \
    ::mbcd_test::check(threw_, "throws: " #stmt, __FILE__, __LINE__);    \
  } while (0)
// printf-style message: CHECKF(cond, "fmt", args...)
#define CHECKF(cond, ...)                                                  \
  do {                                                                     \
    if (!(cond)) {                                                         \
      ++::mbcd_test::failures();                                           \
      std::fprintf(stderr, "FAIL %s:%d: %s: ", __FILE__, __LINE__, #cond); \
      std::fprintf(stderr, __VA_ARGS__);                                   \
      std::fprintf(stderr, "\n");                                          \
    }                                                                      \
  } while (0)

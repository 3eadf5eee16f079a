// Assertions on error messages, shared by every test file: an error must say what was expected
// and what was found, so tests check the message, not only that something threw.
#pragma once

#include <gtest/gtest.h>

#include <initializer_list>
#include <string>

#include "tensor/check.h"

namespace pm::testing {

// The message of the pm::Error that `f` throws; a test failure (and "") when it throws none.
template <class F>
std::string error_of(F&& f) {
  try {
    f();
  } catch (const Error& e) {
    return e.what();
  }
  ADD_FAILURE() << "expected a pm::Error";
  return "";
}

// Asserts that `f` throws a pm::Error whose message contains every one of `parts`.
template <class F>
void expect_error(F&& f, std::initializer_list<std::string> parts) {
  const std::string msg = error_of(f);
  for (const std::string& p : parts) EXPECT_NE(msg.find(p), std::string::npos) << "'" << p << "' not in: " << msg;
}

inline bool contains(const std::string& s, const std::string& part) { return s.find(part) != std::string::npos; }

}  // namespace pm::testing

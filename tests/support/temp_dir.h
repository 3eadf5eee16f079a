// Test helpers: a fresh directory under the system temp dir, removed with everything in it when it
// goes out of scope, and a fixture that gives each test its own.
#pragma once

#include <gtest/gtest.h>

#include <stdlib.h>

#include <filesystem>
#include <string>

#include "tensor/check.h"

namespace pm::testing {

struct TempDir {
  std::filesystem::path path;
  explicit TempDir(const std::string& tag = "pm") {
    std::string tmpl = (std::filesystem::temp_directory_path() / (tag + "_XXXXXX")).string();
    PM_CHECK(mkdtemp(tmpl.data()) != nullptr, "mkdtemp failed for ", tmpl);
    path = tmpl;
  }
  ~TempDir() {
    std::error_code ec;
    std::filesystem::remove_all(path, ec);
  }
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  std::string file(const std::string& name) const { return (path / name).string(); }
};

// A fixture whose tests each get a TempDir: path("x.h5") names a file in it.
class TempDirTest : public ::testing::Test {
 protected:
  std::string path(const std::string& name) const { return tmp_.file(name); }
  const std::filesystem::path& dir() const { return tmp_.path; }

 private:
  TempDir tmp_{"pm_test"};
};

}  // namespace pm::testing

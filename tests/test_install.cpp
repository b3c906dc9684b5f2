// cmake --install gives a library a player can link: the example program
// builds against the installed package through CMake and through pkg-config,
// and runs.
#include <gtest/gtest.h>

#include <sstream>

#include "tests/test_support.h"

namespace sr {
namespace {

const std::string kBuildDir = std::string(SR_BIN_DIR) + "/..";
// A sanitizer build installs a library that needs the sanitizer runtime: the
// consumer links it too.
const std::string kSanitizeFlags = SR_SANITIZED ? "-fsanitize=address,undefined" : "";

TEST(Install, ExampleBuildsAgainstTheInstalledPackage) {
  const std::string dir = test::scratch_dir();
  const std::string prefix = dir + "/prefix";
  auto r = test::run("cmake --install " + kBuildDir + " --prefix " + prefix);
  ASSERT_EQ(r.exit_code, 0) << r.stdout_text << r.stderr_text;
  EXPECT_TRUE(test::file_exists(prefix + "/include/stereoretarget/stereoretarget.h"));
  EXPECT_TRUE(test::file_exists(prefix + "/bin/stereoretarget"));

  // CMake package.
  r = test::run("cmake -S " + std::string(SR_SOURCE_DIR) + "/tests/install_consumer -B " + dir +
                "/consumer -G Ninja -DCMAKE_PREFIX_PATH=" + prefix + " -DEXAMPLE_SOURCE=" + SR_SOURCE_DIR +
                "/tools/embed_example.c '-DCMAKE_C_FLAGS=" + kSanitizeFlags + "' && ninja -C " + dir + "/consumer");
  ASSERT_EQ(r.exit_code, 0) << r.stdout_text << r.stderr_text;
  r = test::run("LD_LIBRARY_PATH=" + prefix + "/lib " + dir + "/consumer/embed_example 12");
  ASSERT_EQ(r.exit_code, 0) << r.stdout_text << r.stderr_text;
  EXPECT_NE(r.stdout_text.find("-> 240x180 per eye, frames 480x180"), std::string::npos) << r.stdout_text;
  EXPECT_NE(r.stdout_text.find("received 12 of 12 frames (eof)"), std::string::npos) << r.stdout_text;
  const std::string cmake_output = r.stdout_text;

  // pkg-config.
  r = test::run("PKG_CONFIG_PATH=" + prefix + "/lib/pkgconfig cc " + kSanitizeFlags + " -o " + dir + "/example_pc " +
                SR_SOURCE_DIR +
                "/tools/embed_example.c $(PKG_CONFIG_PATH=" + prefix +
                "/lib/pkgconfig pkg-config --cflags --libs stereoretarget)");
  ASSERT_EQ(r.exit_code, 0) << r.stderr_text;
  r = test::run("LD_LIBRARY_PATH=" + prefix + "/lib " + dir + "/example_pc 12");
  ASSERT_EQ(r.exit_code, 0) << r.stdout_text << r.stderr_text;
  EXPECT_EQ(r.stdout_text, cmake_output);  // same library, same bits
}

TEST(Install, OnlyTheCInterfaceIsExported) {
  const auto r = test::run("nm -D --defined-only " + kBuildDir + "/lib/libstereoretarget.so | awk '{print $3}'");
  ASSERT_EQ(r.exit_code, 0);
  std::istringstream symbols(r.stdout_text);
  std::string symbol;
  int exported = 0;
  while (std::getline(symbols, symbol)) {
    if (symbol.empty()) continue;
    EXPECT_EQ(symbol.rfind("sr_", 0), 0u) << symbol;
    ++exported;
  }
  EXPECT_GE(exported, 10);
}

}  // namespace
}  // namespace sr

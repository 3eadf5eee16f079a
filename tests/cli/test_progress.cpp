// The progress display: the rendered line (rate, ETA, bar) and plain-line throttling off a terminal.
#include <gtest/gtest.h>

#include <cstdio>
#include <string>

#include "cli/progress.h"

namespace pm {
namespace {

TEST(Progress, RenderShowsRateAndEta) {
  const std::string line = cli::Progress::render("train", 250, 1000, 50.0, "loss 0.0412", false);
  EXPECT_NE(line.find(" 25% 250/1000"), std::string::npos) << line;
  EXPECT_NE(line.find("5.00/s"), std::string::npos) << line;
  EXPECT_NE(line.find("elapsed 50s"), std::string::npos) << line;
  EXPECT_NE(line.find("ETA 2m30s"), std::string::npos) << line;  // 750 left at 5/s
  EXPECT_NE(line.find("loss 0.0412"), std::string::npos) << line;
  const std::string bar = cli::Progress::render("sample", 500, 1000, 10.0, "", true);
  EXPECT_NE(bar.find("[##############..............]"), std::string::npos) << bar;
  EXPECT_NE(cli::Progress::render("x", 1, 100, 20.0, "", false).find("20.0s each"), std::string::npos);
}

TEST(Progress, FormatDuration) {
  EXPECT_EQ(cli::format_duration(12.4), "12s");
  EXPECT_EQ(cli::format_duration(185), "3m05s");
  EXPECT_EQ(cli::format_duration(3725), "1h02m");
}

TEST(Progress, PlainLinesAreThrottledAndTheEndIsAlwaysPrinted) {
  std::FILE* f = std::tmpfile();
  ASSERT_NE(f, nullptr);
  {
    cli::Progress p("steps", f, /*tty=*/0);
    for (int i = 1; i <= 1000; ++i) p.update(i, 1000);
  }
  std::rewind(f);
  int lines = 0;
  std::string last;
  char buf[512];
  while (std::fgets(buf, sizeof buf, f)) ++lines, last = buf;
  std::fclose(f);
  EXPECT_EQ(lines, 2);  // the first update, then the final one: the loop is far faster than 5 s
  EXPECT_NE(last.find("100% 1000/1000"), std::string::npos) << last;
  EXPECT_EQ(last.find('\r'), std::string::npos);
}

}  // namespace
}  // namespace pm

// Replays the fuzzer's saved corpus (fuzz/corpus/) through the same decode + validate +
// round-trip function the fuzzer drives. Files named ok_* must be accepted, bad_* must be
// rejected with the error code in their name; every other file (found by the fuzzer)
// must simply be handled without a crash (CheckUntrustedBytes aborts on a broken
// round trip, which fails this test).
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <iterator>

#include "palletdock/proto/codec.h"

namespace palletdock::proto {
namespace {
namespace v1 = palletdock::v1;

TEST(Corpus, EverySavedInputGetsItsExpectedOutcome) {
  const std::filesystem::path dir = std::filesystem::path(PALLETDOCK_SOURCE_DIR) / "fuzz" / "corpus";
  ASSERT_TRUE(std::filesystem::is_directory(dir)) << dir;
  int files = 0, ok = 0, bad = 0;
  for (const auto& entry : std::filesystem::directory_iterator(dir)) {
    if (!entry.is_regular_file()) continue;
    std::ifstream in(entry.path(), std::ios::binary);
    const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    const std::string name = entry.path().filename().string();
    const v1::ErrorCode code = CheckUntrustedBytes(bytes);
    ++files;
    if (name.rfind("ok_", 0) == 0) {
      EXPECT_EQ(code, v1::ERROR_CODE_OK) << name;
      ++ok;
    } else if (name.rfind("bad_", 0) == 0) {
      // bad_<code>_<what>: the expected error code's name in lower case without
      // underscores, e.g. bad_malformed_truncated, bad_invalidargument_nan.
      const std::string expected = name.substr(4, name.find('_', 4) - 4);
      std::string got = v1::ErrorCode_Name(code).substr(std::string("ERROR_CODE_").size());
      std::string folded;
      for (char ch : got)
        if (ch != '_') folded.push_back(static_cast<char>(std::tolower(static_cast<unsigned char>(ch))));
      got = folded;
      EXPECT_EQ(got, expected) << name;
      ++bad;
    }
  }
  EXPECT_GE(ok, 3) << "the seed corpus holds valid messages of several kinds";
  EXPECT_GE(bad, 5) << "and one rejected input per kind of bad input";
  EXPECT_GE(files, ok + bad);
}

}  // namespace
}  // namespace palletdock::proto

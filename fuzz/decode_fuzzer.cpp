// libFuzzer harness: arbitrary bytes through the service's boundary (parse with
// limits, validate, convert to the model types, re-encode). A crash, a sanitizer
// report or an abort from CheckUntrustedBytes (an accepted message that does not
// survive its round trip) is a finding. The saved corpus in fuzz/corpus/ is replayed by
// the main build's tests/proto/corpus_test.cpp through the same function.
#include <cstddef>
#include <cstdint>
#include <string_view>

#include <google/protobuf/stubs/logging.h>

#include "palletdock/proto/codec.h"

// protobuf logs every string field that is not UTF-8; for random input that is noise.
extern "C" int LLVMFuzzerInitialize(int*, char***) {
  google::protobuf::SetLogHandler(nullptr);
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  palletdock::proto::CheckUntrustedBytes(std::string_view(reinterpret_cast<const char*>(data), size));
  return 0;
}

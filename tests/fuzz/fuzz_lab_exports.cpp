// libFuzzer target: the Nexus CSV, QTM TSV and Motive CSV readers and the content sniffer on
// arbitrary text (typed error or a trial, never a crash); a trial read is encoded back.
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "markerfill/formats/lab_exports.hpp"
#include "markerfill/formats/trial_io.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace markerfill::formats;
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  (void)format_from_content(text);
  if (Result<Trial> nexus = parse_nexus_csv(text, "fuzz.csv"); nexus.ok()) {
    (void)encode_nexus_csv(*nexus, "fuzz.csv");
  }
  if (Result<Trial> qtm = parse_qtm_tsv(text, "fuzz.tsv"); qtm.ok()) {
    (void)encode_qtm_tsv(*qtm, "fuzz.tsv");
  }
  (void)parse_motive_csv(text, "fuzz.csv");
  return 0;
}

// Fuzzes the MetaImage reader (io::read_rf, io::read_float_map).
//
// Input: the .mhd header text, a NUL byte, then the bytes of the data file.
// Both are written into this process's scratch folder as frame.mhd and
// frame.raw, so a header naming `ElementDataFile = frame.raw` reaches the data
// (any other name must give an error). Checked:
// - the only exception is io::MetaImageError, and its message names the file
//   (it starts with "MetaImage <path in the scratch folder>");
// - an image that reads is consistent (data size = lines x samples) and writes
//   back with io::write, and re-reads to the same image (the header documents
//   that the writer never produces a file the reader rejects, losslessly);
// - an RF_2D image is written in UsTK's layout: the data file is the scan
//   lines one after the other, little-endian (metaimage.hpp, table).
#include <cstdint>
#include <cstring>
#include <string>
#include <type_traits>

#include "fuzz_support.hpp"
#include "palpa/io/metaimage.hpp"

namespace {

using namespace palpa;
namespace fs = std::filesystem;
constexpr const char* kName = "fuzz_metaimage";

template <class T>
bool same(const io::PreScanImage<T>& a, const io::PreScanImage<T>& b) {
  // Bitwise data comparison: NaN markers of float maps must survive as they are.
  return a.geometry == b.geometry && a.lines == b.lines && a.samples == b.samples &&
         a.data.size() == b.data.size() &&
         (a.data.empty() || std::memcmp(a.data.data(), b.data.data(), a.data.size() * sizeof(T)) == 0) &&
         a.timestamp_s == b.timestamp_s && a.frame_id == b.frame_id && a.offset[0] == b.offset[0] &&
         a.offset[1] == b.offset[1] && a.spacing[0] == b.spacing[0] && a.spacing[1] == b.spacing[1];
}

void check_message(const io::MetaImageError& e, const fs::path& dir) {
  const std::string msg = e.what();
  if (msg.rfind("MetaImage " + dir.string(), 0) != 0) {
    fuzz::finding(kName, "MetaImageError does not name the file: " + msg);
  }
}

/// Reads with `read`; on success checks the image and its write/read round trip.
template <class Read>
void read_and_round_trip(const fs::path& dir, const fs::path& mhd, Read read) {
  using Image = decltype(read(mhd));
  Image img;
  try {
    img = read(mhd);
  } catch (const io::MetaImageError& e) {
    check_message(e, dir);
    fuzz::note(kName, e.what());
    return;
  }
  if (img.lines <= 0 || img.samples <= 0 ||
      img.data.size() != static_cast<std::size_t>(img.lines) * static_cast<std::size_t>(img.samples)) {
    fuzz::finding(kName, "an accepted image has inconsistent dimensions");
  }
  const fs::path copy = dir / "copy.mhd";
  try {
    io::write(copy, img);
  } catch (const io::MetaImageError& e) {
    fuzz::finding(kName, std::string("an image the reader accepted cannot be written: ") + e.what());
  }
  if constexpr (std::is_same_v<Image, io::RfFrame>) {
    // RF_2D on disk is the line-contiguous memory buffer, little-endian (UsTK's layout).
    const std::string raw = fuzz::read_file(dir / "copy.raw");
    bool same_bytes = raw.size() == img.data.size() * sizeof(std::int16_t);
    for (std::size_t k = 0; same_bytes && k < img.data.size(); ++k) {
      const auto x = static_cast<std::uint16_t>(img.data[k]);
      same_bytes = static_cast<unsigned char>(raw[2 * k]) == (x & 0xffu) &&
                   static_cast<unsigned char>(raw[2 * k + 1]) == (x >> 8);
    }
    if (!same_bytes) {
      fuzz::finding(kName, "the RF_2D data file is not the scan lines one after the other (UsTK layout)");
    }
  }
  Image back;
  try {
    back = read(copy);
  } catch (const io::MetaImageError& e) {
    fuzz::finding(kName, std::string("the writer produced a file the reader rejects: ") + e.what());
  }
  if (!same(img, back)) {
    fuzz::finding(kName, "write/read round trip changed the image");
  }
  fuzz::note(kName, "accepted, round trip ok");
}

} // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const fs::path& dir = fuzz::scratch_dir(kName);
  // (no structured binding: clang 14 cannot capture one in a lambda)
  const auto parts = fuzz::split_at_nul(data, size);
  const std::string_view header = parts.first;
  const std::string_view raw = parts.second;
  const fs::path mhd = dir / "frame.mhd";
  fuzz::write_file(mhd, header);
  fuzz::write_file(dir / "frame.raw", raw);
  fuzz::guarded(kName, [&] {
    read_and_round_trip(dir, mhd, [](const fs::path& p) { return io::read_rf(p); });
    read_and_round_trip(dir, mhd,
                        [](const fs::path& p) { return io::read_float_map(p, io::NanPolicy::reject); });
    read_and_round_trip(dir, mhd,
                        [](const fs::path& p) { return io::read_float_map(p, io::NanPolicy::allow); });
  });
  return 0;
}

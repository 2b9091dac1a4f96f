/// @file
/// MetaImage reader/writer; the format and the rules are in metaimage.hpp.
/// Hand-written because no Debian package provides a small MetaImage library
/// with UsTK's ultrasound keys (ITK's MetaIO comes only inside ITK).

#include "palpa/io/metaimage.hpp"
#include "palpa/io/text.hpp"

#include <algorithm>
#include <array>
#include <bit>
#include <charconv>
#include <cmath>
#include <cstring>
#include <fstream>
#include <limits>
#include <map>
#include <string_view>
#include <system_error>
#include <type_traits>
#include <vector>

namespace palpa::io {
namespace {

namespace fs = std::filesystem;

/// A header larger than this is not a MetaImage header (guards against
/// reading a data file or garbage as text).
constexpr std::uintmax_t kMaxHeaderBytes = 1u << 20;
/// Longest value quoted verbatim in an error message.
constexpr std::size_t kMaxQuotedChars = 80;
/// MetaImage `Timestamp` unit (UsTK: milliseconds since epoch) per second.
constexpr double kMsPerSecond = 1000.0;
/// 2^64: the first millisecond count that does not fit UsTK's uint64.
constexpr double kUint64Limit = 18446744073709551616.0;

std::string quote(std::string_view s) {
  std::string out = "'";
  for (std::size_t i = 0; i < s.size() && i < kMaxQuotedChars; ++i) {
    const auto c = static_cast<unsigned char>(s[i]);
    if (c < 0x20 || c == 0x7f) {
      constexpr std::string_view hex = "0123456789abcdef";
      out += "\\x";
      out += hex[c >> 4];
      out += hex[c & 0xf];
    } else {
      out += static_cast<char>(c);
    }
  }
  if (s.size() > kMaxQuotedChars) {
    out += "...";
  }
  out += "'";
  return out;
}

[[noreturn]] void fail(const fs::path& file, const std::string& what) {
  throw MetaImageError("MetaImage " + file.string() + ": " + what);
}

// ---------------------------------------------------------------- formatting

/// Shortest text that reads back to exactly `x` (std::to_chars guarantee).
/// `fmt` = fixed gives the shortest fixed-notation text (for UsTK's integer
/// frequencies); any double fits the buffer (at most ~330 characters in fixed).
std::string format_real(double x, std::chars_format fmt = std::chars_format::general) {
  std::array<char, 512> buf{};
  auto r = (fmt == std::chars_format::general) ? std::to_chars(buf.data(), buf.data() + buf.size(), x)
                                               : std::to_chars(buf.data(), buf.data() + buf.size(), x, fmt);
  if (r.ec != std::errc{}) {
    r = std::to_chars(buf.data(), buf.data() + buf.size(), x); // shortest form: always fits
  }
  return {buf.data(), r.ptr};
}

template <class Int>
std::string format_int(Int x) {
  std::array<char, 32> buf{};
  const auto r = std::to_chars(buf.data(), buf.data() + buf.size(), x);
  return {buf.data(), r.ptr};
}

// ------------------------------------------------------------------- parsing

struct Entry {
  std::string value;
  int line = 0;
};

bool valid_key(std::string_view key) {
  return !key.empty() && std::all_of(key.begin(), key.end(), [](char c) {
    return (c >= 'A' && c <= 'Z') || (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '_';
  });
}

/// The header's `Key = Value` lines, validated as text, with line numbers.
class KeyValues {
public:
  explicit KeyValues(const fs::path& mhd) : file_(mhd) {
    std::error_code ec;
    const auto status = fs::status(mhd, ec);
    if (ec || !fs::exists(status)) {
      fail(mhd, "cannot open header: file not found");
    }
    if (!fs::is_regular_file(status)) {
      fail(mhd, "cannot read header: expected a regular file");
    }
    const auto bytes = fs::file_size(mhd, ec);
    if (ec) {
      fail(mhd, "cannot read header size: " + ec.message());
    }
    if (bytes > kMaxHeaderBytes) {
      fail(mhd, "header is " + format_int(bytes) + " bytes: expected a text header of at most " +
                    format_int(kMaxHeaderBytes) + " bytes");
    }
    std::ifstream in(mhd, std::ios::binary);
    std::string text(static_cast<std::size_t>(bytes), '\0');
    if (!in || !in.read(text.data(), static_cast<std::streamsize>(text.size()))) {
      fail(mhd, "cannot read header");
    }
    parse(text);
  }

  [[nodiscard]] const fs::path& file() const noexcept { return file_; }

  [[nodiscard]] const Entry* find(std::string_view key) const {
    const auto it = entries_.find(key);
    return it == entries_.end() ? nullptr : &it->second;
  }

  [[nodiscard]] const Entry& need(std::string_view key, std::string_view expected) const {
    const Entry* e = find(key);
    if (e == nullptr) {
      fail(file_, "missing required key '" + std::string(key) + "': expected " + std::string(expected));
    }
    return *e;
  }

  [[noreturn]] void bad(std::string_view key, const Entry& e, std::string_view expected) const {
    fail(file_, "line " + format_int(e.line) + ": key '" + std::string(key) + "' = " + quote(e.value) +
                    ": expected " + std::string(expected));
  }

private:
  void parse(std::string_view text) {
    int line_no = 0;
    std::size_t pos = 0;
    while (pos <= text.size()) {
      std::size_t end = text.find('\n', pos);
      if (end == std::string_view::npos) {
        end = text.size();
      }
      ++line_no;
      parse_line(text.substr(pos, end - pos), line_no);
      pos = end + 1;
    }
  }

  void parse_line(std::string_view raw, int line_no) {
    const std::string where = "line " + format_int(line_no) + ": ";
    for (const char ch : raw) {
      const auto c = static_cast<unsigned char>(ch);
      if ((c < 0x20 && c != '\t' && c != '\r') || c == 0x7f) {
        fail(file_, where + quote(raw) + ": expected text (control byte in header)");
      }
    }
    const std::string_view line = text::trim(raw);
    if (line.empty()) {
      return;
    }
    const std::size_t eq = line.find('=');
    if (eq == std::string_view::npos) {
      fail(file_, where + quote(line) + ": expected 'Key = Value'");
    }
    const std::string_view key = text::trim(line.substr(0, eq));
    const std::string_view value = text::trim(line.substr(eq + 1));
    if (!valid_key(key)) {
      fail(file_, where + "key " + quote(key) + ": expected a key of letters, digits or '_'");
    }
    if (key == "Comment") {
      return; // UsTK writes many Comment lines; they carry no data.
    }
    const auto [it, inserted] = entries_.try_emplace(std::string(key), Entry{});
    if (!inserted) {
      fail(file_, where + "key '" + std::string(key) + "' given twice (first on line " +
                      format_int(it->second.line) + "): expected each key once");
    }
    it->second = Entry{std::string(value), line_no};
  }

  fs::path file_;
  std::map<std::string, Entry, std::less<>> entries_;
};

double parse_real(const KeyValues& kv, std::string_view key, const Entry& e, std::string_view token,
                  std::string_view expected) {
  if (!token.empty() && token.front() == '+') {
    token.remove_prefix(1);
  }
  double x = 0.0;
  const auto r = std::from_chars(token.data(), token.data() + token.size(), x);
  if (token.empty() || r.ec != std::errc{} || r.ptr != token.data() + token.size() || !std::isfinite(x)) {
    kv.bad(key, e, expected);
  }
  return x;
}

double real_value(const KeyValues& kv, std::string_view key, const Entry& e, std::string_view expected) {
  const auto tokens = text::split_blanks(e.value);
  if (tokens.size() != 1) {
    kv.bad(key, e, expected);
  }
  return parse_real(kv, key, e, tokens[0], expected);
}

template <class Int>
Int int_value(const KeyValues& kv, std::string_view key, const Entry& e, std::string_view token,
              std::string_view expected) {
  Int x = 0;
  const auto r = std::from_chars(token.data(), token.data() + token.size(), x);
  if (token.empty() || r.ec != std::errc{} || r.ptr != token.data() + token.size()) {
    kv.bad(key, e, expected);
  }
  return x;
}

bool bool_value(const KeyValues& kv, std::string_view key, const Entry& e) {
  const std::string_view v = e.value;
  if (v == "True" || v == "true" || v == "1") {
    return true;
  }
  if (v == "False" || v == "false" || v == "0") {
    return false;
  }
  kv.bad(key, e, "a boolean (True, False, true, false, 1 or 0)");
}

/// Two reals (line, sample) for ElementSpacing / Offset.
void pair_value(const KeyValues& kv, std::string_view key, const Entry& e, double out[2]) {
  const std::string expected = "NDims = 2 finite numbers (line sample)";
  const auto tokens = text::split_blanks(e.value);
  if (tokens.size() != 2) {
    kv.bad(key, e, expected);
  }
  out[0] = parse_real(kv, key, e, tokens[0], expected);
  out[1] = parse_real(kv, key, e, tokens[1], expected);
}

/// Resolves `name` against the header's folder; rejects anything outside it.
fs::path resolve_data_file(const KeyValues& kv, const Entry& e) {
  const std::string_view key = "ElementDataFile";
  if (e.value.empty()) {
    kv.bad(key, e, "the name of the data file, relative to the header's folder");
  }
  if (text::iequals(e.value, "LOCAL")) {
    kv.bad(key, e, "a separate data file (LOCAL, data inside the header, is not supported)");
  }
  if (text::iequals(e.value, "LIST")) {
    kv.bad(key, e, "a single data file (LIST of slice files is not supported)");
  }
  if (e.value.find('%') != std::string::npos) {
    kv.bad(key, e, "a single data file (file-name patterns are not supported)");
  }
  const fs::path rel(e.value);
  if (rel.has_root_path()) {
    kv.bad(key, e, "a path relative to the header's folder (absolute paths are rejected)");
  }
  fs::path dir = kv.file().parent_path();
  if (dir.empty()) {
    dir = ".";
  }
  std::error_code ec;
  const fs::path base = fs::weakly_canonical(dir, ec);
  if (ec) {
    fail(kv.file(), "cannot resolve the header's folder: " + ec.message());
  }
  fs::path full = fs::weakly_canonical(dir / rel, ec);
  if (ec) {
    kv.bad(key, e, "a resolvable path (" + ec.message() + ")");
  }
  const auto [b, f] = std::mismatch(base.begin(), base.end(), full.begin(), full.end());
  if (b != base.end() || f == full.end()) {
    kv.bad(key, e,
           "a file inside the header's folder " + base.string() + " (resolves to " + full.string() + ")");
  }
  return full;
}

std::uint64_t timestamp_ms(double timestamp_s) {
  return static_cast<std::uint64_t>(std::floor(timestamp_s * kMsPerSecond));
}

bool timestamp_ok(double timestamp_s) {
  return std::isfinite(timestamp_s) && timestamp_s >= 0.0 &&
         std::floor(timestamp_s * kMsPerSecond) < kUint64Limit;
}

/// The range checks shared by reader and writer (reals are already finite
/// numbers here). `prefix` says whether we read or write.
void check_values(const fs::path& file, const std::string& prefix, const ProbeGeometry& g,
                  const double spacing[2], const double offset[2]) {
  const auto positive = [&](const char* key, double x, const char* unit) {
    if (!(std::isfinite(x) && x > 0.0)) {
      fail(file, prefix + "key '" + key + "' = " + format_real(x) + ": expected a finite value > 0" + unit);
    }
  };
  positive("ScanLinePitch", g.scan_line_pitch, g.convex ? " (rad)" : " (m)");
  positive("TransmitFrequency", g.transmit_frequency_hz, " (Hz)");
  positive("SamplingFrequency", g.sampling_frequency_hz, " (Hz)");
  positive("AxialResolution", g.axial_resolution_m, " (m per sample)");
  if (g.convex) {
    positive("TransducerRadius", g.transducer_radius_m, " (m) for a convex probe");
  } else if (!(std::isfinite(g.transducer_radius_m) && g.transducer_radius_m >= 0.0)) {
    fail(file, prefix + "key 'TransducerRadius' = " + format_real(g.transducer_radius_m) +
                   ": expected a finite value >= 0 (m; 0 for a linear probe)");
  }
  for (int i = 0; i < 2; ++i) {
    positive("ElementSpacing", spacing[i], " (source-RF pixels)");
    if (!std::isfinite(offset[i])) {
      fail(file, prefix + "key 'Offset' = " + format_real(offset[i]) + ": expected finite values");
    }
  }
}

// ---------------------------------------------------------------- data files

template <class T>
T load_element(const unsigned char* p, bool swap) {
  std::array<unsigned char, sizeof(T)> b{};
  std::memcpy(b.data(), p, sizeof(T));
  if (swap) {
    std::reverse(b.begin(), b.end());
  }
  T x{};
  std::memcpy(&x, b.data(), sizeof(T));
  return x;
}

template <class T>
void store_element(unsigned char* p, T x, bool swap) {
  std::array<unsigned char, sizeof(T)> b{};
  std::memcpy(b.data(), &x, sizeof(T));
  if (swap) {
    std::reverse(b.begin(), b.end());
  }
  std::memcpy(p, b.data(), sizeof(T));
}

void check_finite_map(const fs::path& file, const FloatMap& map, NanPolicy nan, const std::string& prefix);

template <class T>
PreScanImage<T> read_image(const fs::path& mhd, ElementType want_type, const char* type_name,
                           const char* image_type, [[maybe_unused]] NanPolicy nan) {
  const MetaHeader h = parse_header(mhd);
  if (h.element_type != want_type) {
    fail(mhd, std::string("key 'ElementType' = ") +
                  (h.element_type == ElementType::met_short ? "MET_SHORT" : "MET_FLOAT") + ": expected " +
                  type_name + " for this reader");
  }
  if (h.image_type != image_type) {
    fail(mhd, "key 'UltrasoundImageType' = " + quote(h.image_type) + ": expected " + image_type +
                  " for this reader");
  }
  const fs::path& raw = h.data_file;
  std::error_code ec;
  const auto status = fs::status(raw, ec);
  if (ec || !fs::exists(status)) {
    fail(raw, "data file named by ElementDataFile in " + mhd.string() + " not found");
  }
  if (!fs::is_regular_file(status)) {
    fail(raw, "data file named by ElementDataFile in " + mhd.string() + ": expected a regular file");
  }
  const std::uintmax_t file_bytes = fs::file_size(raw, ec);
  if (ec) {
    fail(raw, "cannot read size: " + ec.message());
  }
  const std::uint64_t count = static_cast<std::uint64_t>(h.lines) * static_cast<std::uint64_t>(h.samples);
  const std::uint64_t data_bytes = count * sizeof(T); // lines, samples < 2^31: no overflow
  const std::string dims = "DimSize = " + format_int(h.lines) + " " + format_int(h.samples) + " x " +
                           format_int(sizeof(T)) + " bytes = " + format_int(data_bytes) + " data bytes";
  std::uintmax_t start = 0;
  if (h.header_size >= 0) {
    const auto skip = static_cast<std::uintmax_t>(h.header_size);
    const std::string need = (skip > 0 ? " after HeaderSize = " + format_int(skip) : "");
    if (file_bytes < skip || file_bytes - skip < data_bytes) {
      fail(raw, "truncated: file has " + format_int(file_bytes) + " bytes, expected " + dims + need +
                    " (header " + mhd.string() + ")");
    }
    if (file_bytes - skip > data_bytes) {
      fail(raw, "size mismatch: file has " + format_int(file_bytes) + " bytes, expected " + dims + need +
                    " (header " + mhd.string() + ")");
    }
    start = skip;
  } else {
    if (file_bytes < data_bytes) {
      fail(raw, "truncated: file has " + format_int(file_bytes) + " bytes, expected at least " + dims +
                    " (HeaderSize = -1, header " + mhd.string() + ")");
    }
    start = file_bytes - data_bytes;
  }

  std::vector<unsigned char> buf(static_cast<std::size_t>(data_bytes));
  std::ifstream in(raw, std::ios::binary);
  if (!in || !in.seekg(static_cast<std::streamoff>(start)) ||
      !in.read(reinterpret_cast<char*>(buf.data()), static_cast<std::streamsize>(buf.size()))) {
    fail(raw, "cannot read " + format_int(data_bytes) + " bytes at offset " + format_int(start));
  }

  PreScanImage<T> img(h.geometry, h.lines, h.samples);
  img.timestamp_s = h.timestamp_s;
  img.frame_id = h.frame_id;
  for (int i = 0; i < 2; ++i) {
    img.offset[i] = h.offset[i];
    img.spacing[i] = h.spacing[i];
  }
  const bool swap = h.msb != (std::endian::native == std::endian::big);
  const auto lines = static_cast<std::size_t>(h.lines);
  const auto samples = static_cast<std::size_t>(h.samples);
  if (h.order == DataOrder::sample_fastest) {
    // Disk element (u * samples + v) is memory element (u * samples + v).
    for (std::size_t k = 0; k < count; ++k) {
      img.data[k] = load_element<T>(buf.data() + k * sizeof(T), swap);
    }
  } else {
    // Disk element (u + v * lines) -> memory element (u * samples + v).
    for (std::size_t v = 0; v < samples; ++v) {
      for (std::size_t u = 0; u < lines; ++u) {
        img.data[u * samples + v] = load_element<T>(buf.data() + (v * lines + u) * sizeof(T), swap);
      }
    }
  }
  if constexpr (std::is_same_v<T, float>) {
    check_finite_map(raw, img, nan, "");
  }
  return img;
}

void check_finite_map(const fs::path& file, const FloatMap& map, NanPolicy nan, const std::string& prefix) {
  for (int u = 0; u < map.lines; ++u) {
    for (int v = 0; v < map.samples; ++v) {
      const float x = map.at(u, v);
      if (std::isinf(x) || (std::isnan(x) && nan == NanPolicy::reject)) {
        fail(file, prefix + "element (line " + format_int(u) + ", sample " + format_int(v) +
                       ") = " + (std::isnan(x) ? "NaN" : (x > 0 ? "+Inf" : "-Inf")) +
                       (nan == NanPolicy::reject ? ": expected a finite value (NanPolicy::reject)"
                                                 : ": expected a finite value or NaN"));
      }
    }
  }
}

void write_file_atomically(const fs::path& path, const char* data, std::size_t size) {
  fs::path tmp = path;
  tmp += ".tmp";
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) {
      fail(path, "cannot open " + tmp.string() + " for writing");
    }
    out.write(data, static_cast<std::streamsize>(size));
    out.close();
    if (!out) {
      std::error_code ignored;
      fs::remove(tmp, ignored);
      fail(path, "cannot write " + format_int(size) + " bytes to " + tmp.string());
    }
  }
  std::error_code ec;
  fs::rename(tmp, path, ec);
  if (ec) {
    std::error_code ignored;
    fs::remove(tmp, ignored);
    fail(path, "cannot rename " + tmp.string() + " into place: " + ec.message());
  }
}

template <class T>
void write_image(const fs::path& mhd, const PreScanImage<T>& img, const char* type_name,
                 const char* image_type) {
  const std::string pre = "cannot write: ";
  if (img.lines <= 0 || img.samples <= 0) {
    fail(mhd, pre + "DimSize = " + format_int(img.lines) + " " + format_int(img.samples) +
                  ": expected positive lines and samples");
  }
  const std::size_t count = static_cast<std::size_t>(img.lines) * static_cast<std::size_t>(img.samples);
  if (img.data.size() != count) {
    fail(mhd, pre + "data has " + format_int(img.data.size()) + " elements: expected lines x " +
                  "samples = " + format_int(count));
  }
  check_values(mhd, pre, img.geometry, img.spacing, img.offset);
  if (!timestamp_ok(img.timestamp_s)) {
    fail(mhd, pre + "key 'PalpaTimestamp' = " + format_real(img.timestamp_s) +
                  ": expected a finite time >= 0 s (UsTK stores uint64 ms)");
  }
  const fs::path name = mhd.filename();
  if (name.empty() || name == "." || name == "..") {
    fail(mhd, pre + "expected a header file name");
  }
  fs::path raw_name = mhd.stem();
  raw_name += ".raw";
  if (raw_name == name) {
    fail(mhd, pre + "the header name ends in .raw: expected a name whose data file " + raw_name.string() +
                  " differs from the header");
  }
  const std::string raw_str = raw_name.string();
  if (raw_str.find('%') != std::string::npos || text::trim(raw_str) != raw_str ||
      text::iequals(raw_name.stem().string(), "LOCAL") || text::iequals(raw_name.stem().string(), "LIST")) {
    fail(mhd,
         pre + "data file name " + quote(raw_str) + ": expected no '%' and no leading or trailing blanks");
  }

  // Data: little-endian, in the image type's order (metaimage.hpp, table).
  const DataOrder order = data_order_of(image_type);
  const bool swap = std::endian::native == std::endian::big;
  const auto lines = static_cast<std::size_t>(img.lines);
  const auto samples = static_cast<std::size_t>(img.samples);
  std::vector<unsigned char> buf(count * sizeof(T));
  if (order == DataOrder::sample_fastest) {
    // Memory u * samples + v -> disk u * samples + v (UsTK RF_2D: each line contiguous).
    for (std::size_t k = 0; k < count; ++k) {
      store_element<T>(buf.data() + k * sizeof(T), img.data[k], swap);
    }
  } else {
    // Memory u * samples + v -> disk u + v * lines (MetaIO order).
    for (std::size_t v = 0; v < samples; ++v) {
      for (std::size_t u = 0; u < lines; ++u) {
        store_element<T>(buf.data() + (v * lines + u) * sizeof(T), img.data[u * samples + v], swap);
      }
    }
  }

  const ProbeGeometry& g = img.geometry;
  std::string t;
  const auto kv = [&t](std::string_view key, const std::string& value) {
    t.append(key).append(" = ").append(value).append("\n");
  };
  kv("ObjectType", "Image");
  kv("NDims", "2");
  kv("DimSize", format_int(img.lines) + " " + format_int(img.samples));
  kv("ElementSpacing", format_real(img.spacing[0]) + " " + format_real(img.spacing[1]));
  kv("Offset", format_real(img.offset[0]) + " " + format_real(img.offset[1]));
  kv("ElementType", type_name);
  kv("ElementByteOrderMSB", "False");
  kv("Comment", order == DataOrder::sample_fastest
                    ? "DimSize is lines samples, but the sample index varies fastest in the data file "
                      "(each scan line contiguous, as UsTK writes RF_2D)."
                    : "DimSize is lines samples; the scan-line index varies fastest in the data file "
                      "(MetaIO order).");
  kv("ElementDataFile", raw_str);
  kv("Comment", "ElementSpacing and Offset are in source-RF pixels (line, sample).");
  kv("UltrasoundImageType", image_type);
  kv("PalpaDataOrder", to_string(order));
  kv("Comment", "1 if the transducer is convex, 0 if linear.");
  kv("IsTransducerConvex", g.convex ? "1" : "0");
  kv("Comment", "Radius of the convex transducer (m); 0 for a linear probe.");
  kv("TransducerRadius", format_real(g.transducer_radius_m));
  kv("Comment", "Angle (rad, convex) or distance (m, linear) between two scan lines.");
  kv("ScanLinePitch", format_real(g.scan_line_pitch));
  kv("Comment", "Transmit and sampling frequencies (Hz).");
  kv("TransmitFrequency", format_real(g.transmit_frequency_hz, std::chars_format::fixed));
  kv("SamplingFrequency", format_real(g.sampling_frequency_hz, std::chars_format::fixed));
  kv("Comment", "Distance between two successive RF samples of a scan line (m).");
  kv("AxialResolution", format_real(g.axial_resolution_m));
  kv("Comment", "Timestamp in integer ms; PalpaTimestamp is the exact time in s.");
  kv("Timestamp", format_int(timestamp_ms(img.timestamp_s)));
  kv("PalpaTimestamp", format_real(img.timestamp_s));
  kv("PalpaFrameId", format_int(img.frame_id));

  write_file_atomically(mhd.parent_path() / raw_name, reinterpret_cast<const char*>(buf.data()), buf.size());
  write_file_atomically(mhd, t.data(), t.size());
}

} // namespace

DataOrder data_order_of(std::string_view image_type) noexcept {
  return image_type == kRfImageType ? DataOrder::sample_fastest : DataOrder::line_fastest;
}

const char* to_string(DataOrder order) noexcept {
  return order == DataOrder::sample_fastest ? "SampleFastest" : "LineFastest";
}

MetaHeader parse_header(const std::filesystem::path& mhd) {
  const KeyValues kv(mhd);
  MetaHeader h;
  h.mhd = mhd;

  if (const Entry* e = kv.find("ObjectType"); e != nullptr && e->value != "Image") {
    kv.bad("ObjectType", *e, "Image");
  }

  // Dimensions.
  const Entry& ndims = kv.need("NDims", "NDims = 2");
  if (int_value<long long>(kv, "NDims", ndims, text::trim(ndims.value), "the integer 2") != 2) {
    kv.bad("NDims", ndims, "2 (palpa reads 2-D images only)");
  }
  const Entry& dim = kv.need("DimSize", "DimSize = lines samples");
  const auto dims = text::split_blanks(dim.value);
  if (dims.size() != 2) {
    kv.bad("DimSize", dim, "NDims = 2 entries (lines samples), got " + format_int(dims.size()));
  }
  const std::string dim_expected = "two integers in [1, 2147483647] (lines samples)";
  const auto n_lines = int_value<long long>(kv, "DimSize", dim, dims[0], dim_expected);
  const auto n_samples = int_value<long long>(kv, "DimSize", dim, dims[1], dim_expected);
  constexpr long long max_dim = std::numeric_limits<int>::max();
  if (n_lines < 1 || n_samples < 1 || n_lines > max_dim || n_samples > max_dim) {
    kv.bad("DimSize", dim, dim_expected);
  }
  h.lines = static_cast<int>(n_lines);
  h.samples = static_cast<int>(n_samples);
  if (const Entry* e = kv.find("ElementSpacing")) {
    pair_value(kv, "ElementSpacing", *e, h.spacing);
    if (!(h.spacing[0] > 0.0 && h.spacing[1] > 0.0)) {
      kv.bad("ElementSpacing", *e, "two finite numbers > 0 (source-RF pixels, line sample)");
    }
  }
  int n_offset_keys = 0;
  for (const char* key : {"Offset", "Position", "Origin"}) {
    if (const Entry* e = kv.find(key)) {
      if (++n_offset_keys > 1) {
        kv.bad(key, *e, "only one of Offset, Position, Origin (MetaImage synonyms)");
      }
      pair_value(kv, key, *e, h.offset);
    }
  }

  // Element storage.
  const Entry& type = kv.need("ElementType", "MET_SHORT or MET_FLOAT");
  if (type.value == "MET_SHORT") {
    h.element_type = ElementType::met_short;
  } else if (type.value == "MET_FLOAT") {
    h.element_type = ElementType::met_float;
  } else {
    kv.bad("ElementType", type, "MET_SHORT or MET_FLOAT");
  }
  if (const Entry* e = kv.find("ElementNumberOfChannels")) {
    if (int_value<long long>(kv, "ElementNumberOfChannels", *e, e->value, "1") != 1) {
      kv.bad("ElementNumberOfChannels", *e, "1 (scalar images only)");
    }
  }
  if (const Entry* e = kv.find("CompressedData"); e != nullptr && bool_value(kv, "CompressedData", *e)) {
    kv.bad("CompressedData", *e, "False (compressed data are not supported)");
  }
  if (const Entry* e = kv.find("BinaryData"); e != nullptr && !bool_value(kv, "BinaryData", *e)) {
    kv.bad("BinaryData", *e, "True (ASCII data are not supported)");
  }
  const Entry* element_msb = kv.find("ElementByteOrderMSB");
  const Entry* binary_msb = kv.find("BinaryDataByteOrderMSB");
  if (element_msb != nullptr) {
    h.msb = bool_value(kv, "ElementByteOrderMSB", *element_msb);
  }
  if (binary_msb != nullptr) {
    const bool msb = bool_value(kv, "BinaryDataByteOrderMSB", *binary_msb);
    if (element_msb != nullptr && msb != h.msb) {
      kv.bad("BinaryDataByteOrderMSB", *binary_msb,
             "the same byte order as ElementByteOrderMSB = " + element_msb->value);
    }
    h.msb = msb;
  }
  if (const Entry* e = kv.find("HeaderSize")) {
    h.header_size = int_value<std::int64_t>(kv, "HeaderSize", *e, e->value, "an integer >= -1 (bytes)");
    if (h.header_size < -1) {
      kv.bad("HeaderSize", *e, "an integer >= -1 (bytes)");
    }
  }
  h.data_file = resolve_data_file(kv, kv.need("ElementDataFile", "the data file's name"));

  // Ultrasound keys.
  h.image_type = kv.need("UltrasoundImageType", std::string(kRfImageType) + " or " + kMapImageType).value;
  h.order = data_order_of(h.image_type);
  if (const Entry* e = kv.find("PalpaDataOrder")) {
    const char* want = to_string(h.order);
    if (e->value != to_string(DataOrder::sample_fastest) && e->value != to_string(DataOrder::line_fastest)) {
      kv.bad("PalpaDataOrder", *e, "SampleFastest or LineFastest");
    }
    if (h.image_type != kRfImageType && h.image_type != kMapImageType) {
      kv.bad("PalpaDataOrder", *e,
             "no PalpaDataOrder for UltrasoundImageType = " + quote(h.image_type) + " (only " + kRfImageType +
                 " and " + kMapImageType + " have one)");
    }
    if (e->value != want) {
      kv.bad("PalpaDataOrder", *e,
             std::string(want) + " for UltrasoundImageType = " + h.image_type +
                 (h.order == DataOrder::sample_fastest ? " (UsTK layout: each scan line contiguous)"
                                                       : " (MetaIO order: scan-line index fastest)"));
    }
  }
  ProbeGeometry& g = h.geometry;
  g.convex = bool_value(kv, "IsTransducerConvex", kv.need("IsTransducerConvex", "1 or 0"));
  // Range checks here quote the value as written; the writer applies the same
  // rules through check_values().
  const auto positive = [&kv](const char* key, const char* expected) {
    const Entry& e = kv.need(key, expected);
    const double x = real_value(kv, key, e, expected);
    if (!(x > 0.0)) {
      kv.bad(key, e, expected);
    }
    return x;
  };
  if (const Entry* e = kv.find("TransducerRadius")) {
    const char* expected = g.convex ? "a finite number > 0 (m) for a convex probe"
                                    : "a finite number >= 0 (m; 0 for a linear probe)";
    g.transducer_radius_m = real_value(kv, "TransducerRadius", *e, expected);
    if (g.convex ? !(g.transducer_radius_m > 0.0) : !(g.transducer_radius_m >= 0.0)) {
      kv.bad("TransducerRadius", *e, expected);
    }
  } else if (g.convex) {
    (void)kv.need("TransducerRadius", "the radius (m) of a convex probe");
  } else {
    g.transducer_radius_m = 0.0;
  }
  g.scan_line_pitch = positive("ScanLinePitch", "a finite number > 0 (rad if convex, m if linear)");
  g.transmit_frequency_hz = positive("TransmitFrequency", "a finite number > 0 (Hz)");
  g.sampling_frequency_hz = positive("SamplingFrequency", "a finite number > 0 (Hz)");
  g.axial_resolution_m = positive("AxialResolution", "a finite number > 0 (m per sample)");

  // Time and identity.
  const Entry* ts = kv.find("Timestamp");
  std::uint64_t ms = 0;
  bool have_ms = false;
  if (ts != nullptr) {
    const auto tokens = text::split_blanks(ts->value);
    if (tokens.size() > 1) {
      kv.bad("Timestamp", *ts, "one value (ms) for a single 2-D frame");
    }
    if (tokens.size() == 1) {
      ms = int_value<std::uint64_t>(kv, "Timestamp", *ts, tokens[0], "an unsigned integer (ms since epoch)");
      have_ms = true;
      h.timestamp_s = static_cast<double>(ms) / kMsPerSecond;
      // Near 2^64 ms the time in seconds rounds up to a value whose ms no
      // longer fit a uint64: the writer would refuse the image.
      if (!timestamp_ok(h.timestamp_s)) {
        kv.bad("Timestamp", *ts, "an unsigned integer (ms since epoch) below 2^64 once converted to seconds");
      }
    }
  }
  if (const Entry* e = kv.find("PalpaTimestamp")) {
    const std::string expected = "a finite time >= 0 (s)";
    h.timestamp_s = real_value(kv, "PalpaTimestamp", *e, expected);
    if (!timestamp_ok(h.timestamp_s)) {
      kv.bad("PalpaTimestamp", *e, expected);
    }
    if (have_ms && timestamp_ms(h.timestamp_s) != ms) {
      kv.bad("PalpaTimestamp", *e,
             "a time whose floor in ms equals Timestamp = " + format_int(ms) + " (got " +
                 format_int(timestamp_ms(h.timestamp_s)) + ")");
    }
  }
  if (const Entry* e = kv.find("PalpaFrameId")) {
    h.frame_id = int_value<std::uint64_t>(kv, "PalpaFrameId", *e, e->value, "an unsigned 64-bit integer");
  }
  return h;
}

RfFrame read_rf(const std::filesystem::path& mhd) {
  return read_image<std::int16_t>(mhd, ElementType::met_short, "MET_SHORT", kRfImageType, NanPolicy::reject);
}

FloatMap read_float_map(const std::filesystem::path& mhd, NanPolicy nan) {
  return read_image<float>(mhd, ElementType::met_float, "MET_FLOAT", kMapImageType, nan);
}

void write(const std::filesystem::path& mhd, const RfFrame& frame) {
  write_image(mhd, frame, "MET_SHORT", kRfImageType);
}

void write(const std::filesystem::path& mhd, const FloatMap& map) {
  check_finite_map(mhd, map, NanPolicy::allow, "cannot write: ");
  write_image(mhd, map, "MET_FLOAT", kMapImageType);
}

} // namespace palpa::io

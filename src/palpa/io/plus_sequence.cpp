#include "palpa/io/plus_sequence.hpp"
#include "palpa/io/text.hpp"

#include <algorithm>
#include <bit>
#include <charconv>
#include <cmath>
#include <cstring>
#include <system_error>
#include <utility>

#include <fmt/format.h>

namespace palpa::io {

namespace fs = std::filesystem;

namespace {

// fmt's "{}" for a double is the shortest text that reads back to it.
std::string real(double x) {
  return fmt::format("{}", x);
}

std::string frame_prefix(long i) {
  return fmt::format("Seq_Frame{:04d}_", i);
}

[[noreturn]] void fail(const fs::path& file, const std::string& what) {
  throw MetaImageError("'" + file.string() + "': " + what);
}

double to_real(const fs::path& file, const std::string& key, std::string_view tok) {
  double v = 0.0;
  const auto r = std::from_chars(tok.data(), tok.data() + tok.size(), v);
  if (r.ec != std::errc{} || r.ptr != tok.data() + tok.size() || !std::isfinite(v)) {
    fail(file, fmt::format("{} = '{}': expected a finite number", key, tok));
  }
  return v;
}

long to_int(const fs::path& file, const std::string& key, std::string_view tok) {
  long v = 0;
  const auto r = std::from_chars(tok.data(), tok.data() + tok.size(), v);
  if (r.ec != std::errc{} || r.ptr != tok.data() + tok.size()) {
    fail(file, fmt::format("{} = '{}': expected an integer", key, tok));
  }
  return v;
}

void copy_file_into(std::ofstream& out, const fs::path& from, const fs::path& target) {
  std::ifstream in(from, std::ios::binary);
  if (!in) {
    fail(from, "cannot open the side file to assemble " + target.string());
  }
  std::vector<char> buf(1 << 20);
  while (in) {
    in.read(buf.data(), static_cast<std::streamsize>(buf.size()));
    out.write(buf.data(), in.gcount());
  }
}

} // namespace

std::array<double, 16> plus_transform_from_m(const std::array<double, 16>& m) noexcept {
  std::array<double, 16> r = m;
  r[3] *= kMmPerM;
  r[7] *= kMmPerM;
  r[11] *= kMmPerM;
  return r;
}

// ---------------------------------------------------------------- writer

PlusSequenceWriter::PlusSequenceWriter(fs::path file, const ProbeGeometry& g, int lines, int samples)
    : file_(std::move(file)), geometry_(g), lines_(lines), samples_(samples) {
  if (lines <= 0 || samples <= 0) {
    fail(file_, fmt::format("frame size {} lines x {} samples: expected positive sizes", lines, samples));
  }
  pixels_path_ = file_;
  pixels_path_ += ".pixels.part";
  fields_path_ = file_;
  fields_path_ += ".fields.part";
  pixels_.open(pixels_path_, std::ios::binary | std::ios::trunc);
  fields_.open(fields_path_, std::ios::binary | std::ios::trunc);
  if (!pixels_ || !fields_) {
    fail(file_, "cannot create the side files " + pixels_path_.string() + " and " + fields_path_.string());
  }
}

PlusSequenceWriter::~PlusSequenceWriter() {
  try {
    close();
  } catch (...) { // NOLINT(bugprone-empty-catch): a destructor does not throw; close() reports
  }
}

void PlusSequenceWriter::append(const RfFrame& f, const SequenceFrameInfo& info) {
  if (closed_) {
    fail(file_, "append after close");
  }
  if (f.lines != lines_ || f.samples != samples_ || f.size() != static_cast<std::size_t>(lines_) * samples_) {
    fail(file_, fmt::format("frame {}: {} lines x {} samples, expected {} x {} (DimSize is fixed)", frames_,
                            f.lines, f.samples, lines_, samples_));
  }
  static_assert(std::endian::native == std::endian::little,
                "MET_SHORT little-endian is written as in memory");
  // FM orientation: samples of a line fastest, as in memory.
  pixels_.write(
      reinterpret_cast<const char*>(f.data.data()), // NOLINT(cppcoreguidelines-pro-type-reinterpret-cast)
      static_cast<std::streamsize>(f.size() * sizeof(std::int16_t)));
  const std::string p = frame_prefix(frames_);
  std::string s;
  s += fmt::format("{}FrameNumber = {}\n", p, info.frame_number);
  s += p + "ProbeToReferenceTransform =";
  for (const double v : info.probe_to_reference) {
    s += ' ';
    s += real(v);
  }
  s += '\n';
  s += fmt::format("{}ProbeToReferenceTransformStatus = {}\n", p, info.transform_ok ? "OK" : "INVALID");
  s += fmt::format("{}Timestamp = {}\n", p, real(info.timestamp_s));
  s += fmt::format("{}UnfilteredTimestamp = {}\n", p, real(info.timestamp_s));
  s += fmt::format("{}ContactForce = {}\n", p,
                   std::isfinite(info.contact_force_N) ? real(info.contact_force_N) : std::string("nan"));
  s += fmt::format("{}ImageStatus = {}\n", p, info.image_ok ? "OK" : "INVALID");
  fields_.write(s.data(), static_cast<std::streamsize>(s.size()));
  if (!pixels_ || !fields_) {
    fail(file_, fmt::format("frame {}: cannot write the side files (disk full?)", frames_));
  }
  ++frames_;
}

void PlusSequenceWriter::close() {
  if (closed_) {
    return;
  }
  closed_ = true;
  pixels_.close();
  fields_.close();
  if (!pixels_ || !fields_) {
    fail(file_, "cannot finish the side files");
  }
  const ProbeGeometry& g = geometry_;
  const double pitch_mm = g.line_spacing_m() * kMmPerM;
  std::string h;
  // ObjectType and NDims first, then the image fields sorted by name (as PLUS
  // writes them), then palpa's probe keys (custom fields).
  h += "ObjectType = Image\n";
  h += "NDims = 3\n";
  h += "AnatomicalOrientation = RAI\n";
  h += "BinaryData = True\n";
  h += "BinaryDataByteOrderMSB = False\n";
  h += "CenterOfRotation = 0 0 0\n";
  h += "CompressedData = False\n";
  h += fmt::format("DimSize = {} {} {}\n", samples_, lines_, frames_);
  h += "ElementNumberOfChannels = 1\n";
  h += fmt::format("ElementSpacing = {} {} 1\n", real(g.axial_resolution_m * kMmPerM), real(pitch_mm));
  h += "ElementType = MET_SHORT\n";
  h += "Kinds = domain domain list\n";
  h += "Offset = 0 0 0\n";
  h += "TransformMatrix = 1 0 0 0 1 0 0 0 1\n";
  h += "UltrasoundImageOrientation = FM\n";
  h += "UltrasoundImageType = RF_REAL\n";
  h += fmt::format("IsTransducerConvex = {}\n", g.convex ? 1 : 0);
  h += fmt::format("TransducerRadius = {}\n", real(g.transducer_radius_m));
  h += fmt::format("ScanLinePitch = {}\n", real(g.scan_line_pitch));
  h += fmt::format("TransmitFrequency = {}\n", real(g.transmit_frequency_hz));
  h += fmt::format("SamplingFrequency = {}\n", real(g.sampling_frequency_hz));
  h += fmt::format("AxialResolution = {}\n", real(g.axial_resolution_m));
  fs::path tmp = file_;
  tmp += ".tmp";
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) {
      fail(tmp, "cannot create");
    }
    out.write(h.data(), static_cast<std::streamsize>(h.size()));
    copy_file_into(out, fields_path_, file_);
    const std::string last = "ElementDataFile = LOCAL\n";
    out.write(last.data(), static_cast<std::streamsize>(last.size()));
    copy_file_into(out, pixels_path_, file_);
    out.close();
    if (!out) {
      fail(tmp, "cannot write (disk full?)");
    }
  }
  std::error_code ec;
  fs::rename(tmp, file_, ec);
  if (ec) {
    fail(file_, "cannot rename " + tmp.string() + " into place: " + ec.message());
  }
  fs::remove(pixels_path_, ec);
  fs::remove(fields_path_, ec);
}

// ---------------------------------------------------------------- reader

PlusSequenceReader::PlusSequenceReader(fs::path file) : file_(std::move(file)) {
  in_.open(file_, std::ios::binary);
  if (!in_) {
    fail(file_, "cannot open");
  }
  std::string line;
  bool data_local = false;
  int line_no = 0;
  const std::string prefix = "Seq_Frame";
  while (std::getline(in_, line)) {
    ++line_no;
    const std::string_view l = text::trim(line);
    if (l.empty()) {
      continue;
    }
    const auto eq = l.find('=');
    if (eq == std::string_view::npos) {
      fail(file_, fmt::format("line {} '{}': expected 'Name = Value'", line_no, l));
    }
    const std::string name(text::trim(l.substr(0, eq)));
    const std::string value(text::trim(l.substr(eq + 1)));
    if (line_no == 1 && !(text::iequals(name, "ObjectType") && text::iequals(value, "Image"))) {
      fail(file_, "the first line must be 'ObjectType = Image' (a MetaImage), got '" + std::string(l) + "'");
    }
    if (name.size() > prefix.size() && name.compare(0, prefix.size(), prefix) == 0) {
      const auto us = name.find('_', prefix.size());
      if (us == std::string::npos || us == prefix.size()) {
        fail(file_, fmt::format("line {}: frame field '{}' lacks Seq_Frame<index>_<name>", line_no, name));
      }
      const long idx = to_int(file_, name, std::string_view(name).substr(prefix.size(), us - prefix.size()));
      if (idx < 0 || idx > 10'000'000) {
        fail(file_, fmt::format("line {}: frame index {} out of range", line_no, idx));
      }
      if (frame_fields_.size() <= static_cast<std::size_t>(idx)) {
        frame_fields_.resize(static_cast<std::size_t>(idx) + 1);
      }
      frame_fields_[static_cast<std::size_t>(idx)].emplace_back(name.substr(us + 1), value);
      continue;
    }
    fields_.emplace_back(name, value);
    if (text::iequals(name, "ElementDataFile")) {
      if (!text::iequals(value, "LOCAL")) {
        fail(file_, "ElementDataFile = " + value + ": expected LOCAL (data in the same .mha)");
      }
      data_local = true;
      break;
    }
  }
  if (!data_local) {
    fail(file_, "no 'ElementDataFile = LOCAL' line: the header never ends");
  }
  data_offset_ = static_cast<std::int64_t>(in_.tellg());

  const auto need = [&](const char* key) {
    std::string v = field(key);
    if (v.empty()) {
      fail(file_, std::string("field ") + key + " is missing");
    }
    return v;
  };
  if (to_int(file_, "NDims", need("NDims")) != 3) {
    fail(file_, "NDims = " + field("NDims") + ": expected 3 (2-D frames and the frame axis)");
  }
  const std::string kinds = field("Kinds");
  if (!kinds.empty() && !text::iequals(kinds, "domain domain list") &&
      !text::iequals(kinds, "domain domain time")) {
    fail(file_, "Kinds = " + kinds + ": expected 'domain domain list' (2-D frames in a list)");
  }
  const std::string dim_size = need("DimSize");
  const auto dims = text::split_blanks(dim_size);
  if (dims.size() != 3) {
    fail(file_, "DimSize = " + field("DimSize") + ": expected 3 sizes (x y frames)");
  }
  header_.samples = static_cast<int>(to_int(file_, "DimSize", dims[0]));
  header_.lines = static_cast<int>(to_int(file_, "DimSize", dims[1]));
  header_.frames = static_cast<int>(to_int(file_, "DimSize", dims[2]));
  if (header_.samples <= 0 || header_.lines <= 0 || header_.frames < 0) {
    fail(file_, "DimSize = " + field("DimSize") + ": expected positive frame sizes and a frame count >= 0");
  }
  if (!text::iequals(need("ElementType"), "MET_SHORT")) {
    fail(file_, "ElementType = " + field("ElementType") + ": expected MET_SHORT (RF samples)");
  }
  if (text::iequals(field("CompressedData"), "True")) {
    fail(file_, "CompressedData = True: only uncompressed sequences are read");
  }
  if (text::iequals(field("BinaryData"), "False")) {
    fail(file_, "BinaryData = False: expected binary pixel data");
  }
  if (text::iequals(field("BinaryDataByteOrderMSB"), "True") ||
      text::iequals(field("ElementByteOrderMSB"), "True")) {
    fail(file_, "byte order MSB = True: expected little-endian data");
  }
  const std::string channels = field("ElementNumberOfChannels");
  if (!channels.empty() && to_int(file_, "ElementNumberOfChannels", channels) != 1) {
    fail(file_, "ElementNumberOfChannels = " + channels + ": expected 1");
  }
  header_.image_type = field("UltrasoundImageType");
  if (header_.image_type.empty()) {
    header_.image_type = "BRIGHTNESS"; // what PLUS assumes when the field is absent
  }
  if (header_.image_type != "RF_REAL") {
    fail(file_, "UltrasoundImageType = " + header_.image_type + ": expected RF_REAL (real RF samples)");
  }
  header_.orientation = field("UltrasoundImageOrientation");
  if (header_.orientation != "FM") {
    fail(file_, "UltrasoundImageOrientation = " + header_.orientation +
                    ": expected FM (samples of a scan line fastest, as PLUS stores RF)");
  }
  const std::string spacing = field("ElementSpacing");
  if (!spacing.empty()) {
    const auto sp = text::split_blanks(spacing);
    if (sp.size() != 3) {
      fail(file_, "ElementSpacing = " + spacing + ": expected 3 values (mm)");
    }
    for (std::size_t k = 0; k < 3; ++k) {
      header_.spacing_mm[k] = to_real(file_, "ElementSpacing", sp[k]);
      if (!(header_.spacing_mm[k] > 0.0)) {
        fail(file_, "ElementSpacing = " + spacing + ": expected positive values");
      }
    }
  }
  // palpa's probe keys: all or none.
  const char* const probe_keys[] = {"IsTransducerConvex", "TransducerRadius",  "ScanLinePitch",
                                    "TransmitFrequency",  "SamplingFrequency", "AxialResolution"};
  int present = 0;
  for (const char* k : probe_keys) {
    present += field(k).empty() ? 0 : 1;
  }
  if (present == 6) {
    ProbeGeometry g;
    const std::string convex = field("IsTransducerConvex");
    if (convex != "0" && convex != "1") {
      fail(file_, "IsTransducerConvex = " + convex + ": expected 0 or 1");
    }
    g.convex = convex == "1";
    g.transducer_radius_m = to_real(file_, "TransducerRadius", field("TransducerRadius"));
    g.scan_line_pitch = to_real(file_, "ScanLinePitch", field("ScanLinePitch"));
    g.transmit_frequency_hz = to_real(file_, "TransmitFrequency", field("TransmitFrequency"));
    g.sampling_frequency_hz = to_real(file_, "SamplingFrequency", field("SamplingFrequency"));
    g.axial_resolution_m = to_real(file_, "AxialResolution", field("AxialResolution"));
    if (!(g.scan_line_pitch > 0 && g.transmit_frequency_hz > 0 && g.sampling_frequency_hz > 0 &&
          g.axial_resolution_m > 0 && g.transducer_radius_m >= 0 &&
          (!g.convex || g.transducer_radius_m > 0))) {
      fail(file_,
           "probe keys: expected positive pitch, frequencies, axial resolution (and radius if convex)");
    }
    header_.geometry = g;
  } else if (present != 0) {
    fail(file_, "probe keys: IsTransducerConvex, TransducerRadius, ScanLinePitch, TransmitFrequency, "
                "SamplingFrequency and AxialResolution go together; some are missing");
  }
  // Frame fields.
  if (frame_fields_.size() > static_cast<std::size_t>(header_.frames)) {
    fail(file_, fmt::format("frame fields up to frame {} but DimSize says {} frames",
                            frame_fields_.size() - 1, header_.frames));
  }
  frame_fields_.resize(static_cast<std::size_t>(header_.frames));
  infos_.resize(static_cast<std::size_t>(header_.frames));
  for (int i = 0; i < header_.frames; ++i) {
    SequenceFrameInfo& f = infos_[static_cast<std::size_t>(i)];
    const std::string p = frame_prefix(i);
    const std::string ts = frame_field(i, "Timestamp");
    if (ts.empty()) {
      fail(file_, p + "Timestamp is missing");
    }
    f.timestamp_s = to_real(file_, p + "Timestamp", ts);
    const std::string fn = frame_field(i, "FrameNumber");
    f.frame_number = fn.empty() ? static_cast<std::uint64_t>(i)
                                : static_cast<std::uint64_t>(to_int(file_, p + "FrameNumber", fn));
    const std::string tr = frame_field(i, "ProbeToReferenceTransform");
    if (tr.empty()) {
      f.transform_ok = false;
    } else {
      const auto t = text::split_blanks(tr);
      if (t.size() != 16) {
        fail(file_, fmt::format("{}ProbeToReferenceTransform: {} numbers, expected 16 (4x4 row by row)", p,
                                t.size()));
      }
      for (std::size_t k = 0; k < 16; ++k) {
        f.probe_to_reference[k] = to_real(file_, p + "ProbeToReferenceTransform", t[k]);
      }
      const std::string st = frame_field(i, "ProbeToReferenceTransformStatus");
      f.transform_ok = st.empty() || st == "OK";
      if (!st.empty() && st != "OK" && st != "INVALID") {
        fail(file_, p + "ProbeToReferenceTransformStatus = " + st + ": expected OK or INVALID");
      }
    }
    const std::string is = frame_field(i, "ImageStatus");
    if (!is.empty() && is != "OK" && is != "INVALID") {
      fail(file_, p + "ImageStatus = " + is + ": expected OK or INVALID");
    }
    f.image_ok = is.empty() || is == "OK";
    const std::string force = frame_field(i, "ContactForce");
    f.contact_force_N =
        force.empty() || force == "nan" ? std::nan("") : to_real(file_, p + "ContactForce", force);
  }
  // Data size: exactly the frames (PLUS writes nothing after the pixels).
  std::error_code ec;
  const auto size = static_cast<std::int64_t>(fs::file_size(file_, ec));
  const std::int64_t expected = data_offset_ + static_cast<std::int64_t>(header_.samples) * header_.lines *
                                                   header_.frames *
                                                   static_cast<std::int64_t>(sizeof(std::int16_t));
  if (ec || size != expected) {
    fail(file_, fmt::format("{} bytes, expected {} ({} header bytes + {} frames of {} x {} MET_SHORT)", size,
                            expected, data_offset_, header_.frames, header_.samples, header_.lines));
  }
}

std::string PlusSequenceReader::field(const std::string& name) const {
  for (const auto& [k, v] : fields_) {
    if (k == name) {
      return v;
    }
  }
  return {};
}

std::string PlusSequenceReader::frame_field(int i, const std::string& name) const {
  if (i < 0 || static_cast<std::size_t>(i) >= frame_fields_.size()) {
    return {};
  }
  for (const auto& [k, v] : frame_fields_[static_cast<std::size_t>(i)]) {
    if (k == name) {
      return v;
    }
  }
  return {};
}

void PlusSequenceReader::read_frame(int i, RfFrame& out) {
  if (i < 0 || i >= header_.frames) {
    fail(file_, fmt::format("frame {}: the file has {} frames", i, header_.frames));
  }
  if (out.lines != header_.lines || out.samples != header_.samples) {
    ProbeGeometry g;
    if (header_.geometry) {
      g = *header_.geometry;
    } else {
      g.convex = false;
      g.transducer_radius_m = 0.0;
      g.scan_line_pitch = header_.spacing_mm[1] / kMmPerM;
      g.axial_resolution_m = header_.spacing_mm[0] / kMmPerM;
    }
    out = RfFrame(g, header_.lines, header_.samples);
  }
  const std::int64_t frame_bytes = static_cast<std::int64_t>(header_.samples) * header_.lines *
                                   static_cast<std::int64_t>(sizeof(std::int16_t));
  in_.clear();
  in_.seekg(data_offset_ + frame_bytes * i);
  in_.read(reinterpret_cast<char*>(out.data.data()), // NOLINT(cppcoreguidelines-pro-type-reinterpret-cast)
           static_cast<std::streamsize>(frame_bytes));
  if (!in_) {
    fail(file_, fmt::format("frame {}: cannot read {} bytes", i, frame_bytes));
  }
  const SequenceFrameInfo& f = infos_[static_cast<std::size_t>(i)];
  out.timestamp_s = f.timestamp_s;
  out.frame_id = f.frame_number;
}

} // namespace palpa::io

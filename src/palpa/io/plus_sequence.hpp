#pragma once
/// @file
/// PLUS sequence metafiles (`.igs.mha`, `.seq.mha`): a time series of RF
/// frames with the probe pose, contact force and time stamp of each frame,
/// in the file layout that PLUS (vtkPlusMetaImageSequenceIO /
/// vtkIGSIOMetaImageSequenceIO) and 3D Slicer's Sequences module read.
///
/// Format facts (PLUS user manual "Sequence file", FileSequenceFile.dox, and
/// the PlusLib reader/writer; facts only, no code taken):
/// - one MetaImage, header then data in the same file (`ElementDataFile =
///   LOCAL`, the last header line; the pixel data start right after its
///   newline). `ObjectType = Image` first, `NDims` second, then the image
///   fields (PLUS writes them sorted by name), then the per-frame fields
///   `Seq_Frame<index>_<name> = <value>` (index zero-padded to 4 digits,
///   wider past 9999), then `ElementDataFile`.
/// - a series of 2-D frames is `NDims = 3`, `Kinds = domain domain list`,
///   `DimSize = <x> <y> <frames>`, x fastest on disk.
/// - `UltrasoundImageType`: `BRIGHTNESS` (B-mode), `RF_REAL` (real RF
///   samples), `RF_IQ_LINE`, `RF_I_LINE_Q_LINE`. PLUS stores RF line by line
///   in orientation `FM`: image x = far transducer axis (the samples of a
///   scan line, fastest), image y = marked transducer axis (the scan lines).
///   B-mode is `MF`. That is palpa's memory order (`data[u * samples + v]`),
///   so frames are written as they are: `DimSize = samples lines frames`.
/// - transforms: `<From>To<To>Transform` = 16 numbers, the 4x4 matrix row by
///   row, translation in mm; `...TransformStatus = OK | INVALID`. palpa
///   writes `ProbeToReferenceTransform` = br_M_cp (the probe frame F_cp in
///   the robot base, the reference), in mm.
/// - `Timestamp` (s, filtered), `UnfilteredTimestamp` (s), `FrameNumber`,
///   `ImageStatus = OK | INVALID`; any other `Seq_Frame` field is a custom
///   frame field that PLUS keeps: palpa adds `ContactForce` (N, the force
///   along y_cp at the frame's time). Other top-level fields are kept as
///   custom fields too: palpa writes the UsTK probe keys of metaimage.hpp
///   (IsTransducerConvex, TransducerRadius, ScanLinePitch, TransmitFrequency,
///   SamplingFrequency, AxialResolution; SI units) so that a replay knows the
///   geometry. `ElementSpacing` is in mm: axial sample spacing, then the
///   scan-line pitch (arc length at the transducer face for a convex probe),
///   then 1.
///
/// Streaming: PlusSequenceWriter appends each frame as it comes: the pixels
/// to a side file `<file>.pixels.part`, the frame fields to
/// `<file>.fields.part`; close() writes the final file (header with the
/// frame count, fields, `ElementDataFile = LOCAL`, pixels) and removes the
/// side files. Memory stays one frame whatever the length. Not real time:
/// everything here allocates, does I/O and throws io::MetaImageError naming
/// the file, the field and what was expected.

#include <array>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <optional>
#include <string>
#include <vector>

#include "palpa/io/image.hpp"
#include "palpa/io/metaimage.hpp"

namespace palpa::io {

/// The per-frame fields palpa writes and reads.
struct SequenceFrameInfo {
  std::uint64_t frame_number = 0;              ///< FrameNumber
  double timestamp_s = 0.0;                    ///< Timestamp and UnfilteredTimestamp
  std::array<double, 16> probe_to_reference{}; ///< ProbeToReferenceTransform, row-major, mm
  bool transform_ok = true;                    ///< ProbeToReferenceTransformStatus
  bool image_ok = true;                        ///< ImageStatus
  double contact_force_N = 0.0;                ///< ContactForce (NaN: unknown)
};

/// Row-major 4x4 with the translation converted from m to mm.
[[nodiscard]] std::array<double, 16>
plus_transform_from_m(const std::array<double, 16>& row_major_m) noexcept;

class PlusSequenceWriter final {
public:
  /// Starts `file` (the side files beside it). Frames must all be `lines` x
  /// `samples` with geometry `g`.
  PlusSequenceWriter(std::filesystem::path file, const ProbeGeometry& g, int lines, int samples);
  PlusSequenceWriter(const PlusSequenceWriter&) = delete;
  PlusSequenceWriter& operator=(const PlusSequenceWriter&) = delete;
  PlusSequenceWriter(PlusSequenceWriter&&) = delete;
  PlusSequenceWriter& operator=(PlusSequenceWriter&&) = delete;
  /// Closes without throwing (an error is lost: call close()).
  ~PlusSequenceWriter();

  /// Appends one frame (its size checked). Throws MetaImageError.
  void append(const RfFrame& frame, const SequenceFrameInfo& info);
  /// Writes the final file; idempotent. Throws MetaImageError.
  void close();

  [[nodiscard]] long frames() const noexcept { return frames_; }
  [[nodiscard]] const std::filesystem::path& file() const noexcept { return file_; }

private:
  std::filesystem::path file_, pixels_path_, fields_path_;
  ProbeGeometry geometry_;
  int lines_, samples_;
  std::ofstream pixels_, fields_;
  long frames_ = 0;
  bool closed_ = false;
};

/// A sequence file's header, as read.
struct SequenceHeader {
  int samples = 0;         ///< DimSize[0] (x: far axis for RF)
  int lines = 0;           ///< DimSize[1] (y)
  int frames = 0;          ///< DimSize[2]
  std::string image_type;  ///< UltrasoundImageType (absent: BRIGHTNESS, as PLUS assumes)
  std::string orientation; ///< UltrasoundImageOrientation
  std::array<double, 3> spacing_mm{1.0, 1.0, 1.0};
  std::optional<ProbeGeometry> geometry; ///< the UsTK probe keys when all present
};

/// Reads a sequence file with RF_REAL frames in FM orientation, MET_SHORT,
/// uncompressed (what palpa records; other PLUS variants are rejected with
/// the field named). Frames are read one at a time (memory: one frame).
class PlusSequenceReader final {
public:
  explicit PlusSequenceReader(std::filesystem::path file);

  [[nodiscard]] const SequenceHeader& header() const noexcept { return header_; }
  [[nodiscard]] int frames() const noexcept { return header_.frames; }
  [[nodiscard]] const SequenceFrameInfo& info(int i) const { return infos_.at(static_cast<std::size_t>(i)); }
  /// A top-level field as written ("" when absent).
  [[nodiscard]] std::string field(const std::string& name) const;
  /// A frame field as written ("" when absent), e.g. frame_field(0, "ContactForce").
  [[nodiscard]] std::string frame_field(int i, const std::string& name) const;
  /// Frame i into `out` (resized on the first call; geometry: header().geometry
  /// or, absent, a linear probe from ElementSpacing). Throws MetaImageError.
  void read_frame(int i, RfFrame& out);

private:
  std::filesystem::path file_;
  SequenceHeader header_;
  std::vector<std::pair<std::string, std::string>> fields_;
  std::vector<std::vector<std::pair<std::string, std::string>>> frame_fields_;
  std::vector<SequenceFrameInfo> infos_;
  std::int64_t data_offset_ = 0;
  std::ifstream in_;
};

} // namespace palpa::io

#pragma once
/// @file
/// MetaImage (`.mhd` header + `.raw` data) reader and writer for pre-scan RF
/// frames (`MET_SHORT`) and float maps (`MET_FLOAT`), with the ultrasound
/// header keys UsTK writes for `RF_2D` images (DESIGN.md, "Data formats").
///
/// Sources: the MetaImage/MetaIO format (Kitware, "MetaIO" documentation:
/// `Key = Value` lines, `DimSize` with the first index fastest on disk,
/// `ElementDataFile` relative to the header's folder) and the keys, spelling
/// and value formats of UsTK's `usMetaHeaderParser` (lagadic/ustk,
/// modules/ustk_core/src/io/usMetaHeaderParser.cpp). No code is taken from
/// either; ITK/MetaIO is not packaged in Debian as a small library, and UsTK is
/// not packaged at all, so this parser is written by hand.
///
/// Data layout on disk (issue 13). The order of the elements in the `.raw`
/// file depends on the image type, and the header says which it is:
///
/// | UltrasoundImageType | DimSize       | fastest in the .raw | element (u, v) | PalpaDataOrder |
/// |---------------------|---------------|---------------------|----------------|----------------|
/// | RF_2D               | lines samples | sample v (UsTK)     | u * samples + v| SampleFastest  |
/// | PALPA_MAP_2D        | lines samples | line u (MetaIO)     | u + v * lines  | LineFastest    |
///
/// RF_2D follows UsTK, not the MetaIO rule: UsTK's `usImageRF2D` is
/// column-major (each scan line contiguous in memory) and `usImageIo::write`
/// dumps that buffer, so although its header says `DimSize = lines samples`
/// the *sample* index varies fastest in every RF_2D file UsTK writes or reads
/// (tests/fixtures/ustk/, written by UsTK itself). palpa reads and writes
/// RF_2D the same way, so UsTK and palpa exchange RF files unchanged; a plain
/// MetaIO reader (ITK, 3D Slicer) sees a palpa or UsTK RF_2D file transposed.
/// Float maps are palpa's own type and keep the MetaIO order (first DimSize
/// index fastest) that ITK and 3D Slicer display correctly. palpa writes the
/// order as `PalpaDataOrder` and in a `Comment`; the reader accepts a file
/// without the key (UsTK writes none) and rejects one whose key contradicts
/// its image type. In memory `PreScanImage` is line-contiguous,
/// `data[u * samples + v]`: an RF_2D file is the memory buffer byte for byte
/// (little-endian), a map is transposed on the way in and out.
///
/// What palpa writes, in UsTK's key order (`Key = value`, `\n` line ends):
///
///     ObjectType = Image
///     NDims = 2
///     DimSize = <lines> <samples>
///     ElementSpacing = <spacing[0]> <spacing[1]>     (source-RF pixels; 1 1 for RF)
///     Offset = <offset[0]> <offset[1]>               (source-RF pixels; 0 0 for RF)
///     ElementType = MET_SHORT | MET_FLOAT
///     ElementByteOrderMSB = False
///     Comment = <which index varies fastest in the data file>
///     ElementDataFile = <stem>.raw                   (relative, beside the header)
///     Comment = ...
///     UltrasoundImageType = RF_2D | PALPA_MAP_2D
///     PalpaDataOrder = SampleFastest | LineFastest   (palpa extension, see the table)
///     IsTransducerConvex = 1 | 0                     (UsTK writes the bool as 1/0)
///     TransducerRadius = <m>
///     ScanLinePitch = <rad if convex, m if linear>
///     TransmitFrequency = <Hz>                       (fixed notation: UsTK reads an int)
///     SamplingFrequency = <Hz>                       (fixed notation: UsTK reads an int)
///     AxialResolution = <m per RF sample>
///     Timestamp = <integer ms>                       (UsTK: "ms since epoch")
///     PalpaTimestamp = <s>                           (palpa extension, exact seconds)
///     PalpaFrameId = <uint64>                        (palpa extension)
///
/// UsTK itself (usMetaHeaderParser::parse for RF_2D) writes no ObjectType,
/// Offset or HeaderSize, writes `DimSize = %d %d ` and `ElementSpacing = %f %f `
/// with a trailing blank, `ElementByteOrderMSB = 0`, booleans as 1/0, reals in
/// std::scientific, integer frequencies, several `Comment` lines, and, from
/// usImageIo::write for a 2-D RF image, an empty `Timestamp =`. The reader
/// accepts all of that; palpa's extra keys are ignored by UsTK's reader, which
/// skips unknown keys. MetaIO/ITK readers stop at `ElementDataFile`, so they
/// see the image keys but not the ultrasound keys after it.
///
/// Reals are written in the shortest form that reads back to the same double,
/// so a write/read round trip is lossless.
///
/// Reading rules (each violation throws MetaImageError naming the file, the
/// key or value, and what was expected):
/// - Lines are `Key = Value`; `\r\n` line ends and blank lines are accepted.
///   A non-blank line without `=`, an empty key, or a key that is not
///   `[A-Za-z0-9_]+` is rejected. Unknown keys are tolerated and ignored;
///   any key given twice is rejected, except `Comment` (UsTK writes several).
///   `Offset`, `Position` and `Origin` are MetaImage synonyms: at most one.
/// - Required: `NDims`, `DimSize`, `ElementType`, `ElementDataFile`,
///   `UltrasoundImageType`, `IsTransducerConvex`, `ScanLinePitch`,
///   `TransmitFrequency`, `SamplingFrequency`, `AxialResolution`, and
///   `TransducerRadius` when the probe is convex. Optional with a documented
///   meaning when absent: `ObjectType` (must be `Image` if present),
///   `ElementSpacing` (1 1), `Offset` (0 0), byte order (little-endian),
///   `HeaderSize` (0), `ElementNumberOfChannels` (1), `BinaryData` (True),
///   `CompressedData` (False), `TransducerRadius` for a linear probe (0),
///   `Timestamp` (absent or empty: 0 s, because UsTK's own RF_2D writer leaves
///   it empty), `PalpaTimestamp`, `PalpaFrameId` (0), `PalpaDataOrder` (the
///   image type's order, table above).
/// - Contradictory or unsupported (rejected): `NDims` != 2 or != the number
///   of `DimSize` entries; `ElementSpacing`/`Offset` with a count != `NDims`;
///   `ElementType` other than the one requested (MET_SHORT for read_rf,
///   MET_FLOAT for read_float_map); `UltrasoundImageType` other than RF_2D
///   (read_rf) or PALPA_MAP_2D (read_float_map); `ElementByteOrderMSB` and
///   `BinaryDataByteOrderMSB` both given and different; channels != 1;
///   `CompressedData = True`; `BinaryData = False`; `ElementDataFile = LOCAL`,
///   `LIST`, or a `%` file-name pattern; `HeaderSize` < -1; non-positive
///   `DimSize`, `ElementSpacing`, `ScanLinePitch`, frequencies or
///   `AxialResolution`; a convex probe with `TransducerRadius` <= 0; a
///   negative radius; non-finite or non-numeric values; booleans other than
///   True/False/true/false/1/0; more than one `Timestamp` value (a single
///   2-D frame has one); `Timestamp` and `PalpaTimestamp` disagreeing
///   (Timestamp must equal floor(1000 * PalpaTimestamp)). A linear probe with
///   a positive `TransducerRadius` is *not* contradictory: UsTK ignores the
///   radius for linear probes, and palpa keeps the value so round trips are
///   lossless.
/// - Data file: it must resolve (std::filesystem::weakly_canonical, so
///   symlinks are followed) to a regular file inside the header's folder;
///   absolute paths and `..` escapes are rejected. Its size must be exactly
///   `HeaderSize + lines * samples * sizeof(element)` bytes (larger: size
///   mismatch; smaller: truncated). `HeaderSize = -1` (MetaImage: the data are
///   the last bytes of the file) only requires the file to be large enough.
/// - Big-endian data (`...ByteOrderMSB = True`) are byte-swapped on read.
/// - Float maps: NaN and ±Inf are rejected by default (NanPolicy::reject, for
///   inputs). palpa's strain maps mark invalid estimates with NaN, so reading
///   palpa's own output uses NanPolicy::allow, which accepts NaN but still
///   rejects ±Inf (never a legitimate marker).
///
/// None of these functions is real-time safe: they allocate, do I/O and throw.

#include <cstdint>
#include <filesystem>
#include <stdexcept>
#include <string>
#include <string_view>

#include "palpa/io/image.hpp"

namespace palpa::io {

/// Any problem reading or writing a MetaImage. The message always names the
/// file (the .mhd or the .raw), the key or value at fault, and what was
/// expected.
class MetaImageError : public std::runtime_error {
public:
  using std::runtime_error::runtime_error;
};

/// MetaImage element types palpa reads and writes.
enum class ElementType { met_short, met_float };

/// What read_float_map does with non-finite elements.
enum class NanPolicy {
  reject, ///< any NaN or ±Inf is an error (default: external inputs)
  allow,  ///< NaN accepted (palpa's invalid-estimate marker); ±Inf still an error
};

/// `UltrasoundImageType` values.
inline constexpr const char* kRfImageType = "RF_2D";         ///< UsTK's RF type
inline constexpr const char* kMapImageType = "PALPA_MAP_2D"; ///< palpa extension for float maps

/// Which index varies fastest in the data file (`PalpaDataOrder`; table in
/// the file comment). Both keep `DimSize = lines samples`.
enum class DataOrder {
  sample_fastest, ///< each scan line contiguous: element (u, v) at u * samples + v (RF_2D, UsTK)
  line_fastest,   ///< MetaIO order: element (u, v) at u + v * lines (PALPA_MAP_2D, ITK)
};

/// The order an image type is stored in: RF_2D sample_fastest, anything
/// else (PALPA_MAP_2D) line_fastest.
[[nodiscard]] DataOrder data_order_of(std::string_view image_type) noexcept;

/// `PalpaDataOrder` spelling: "SampleFastest" or "LineFastest".
[[nodiscard]] const char* to_string(DataOrder order) noexcept;

/// A parsed and validated header (everything except the element type asked
/// for and the data file's contents).
struct MetaHeader {
  std::filesystem::path mhd;                   ///< the header file, as given
  std::filesystem::path data_file;             ///< resolved data file, inside mhd's folder
  int lines = 0;                               ///< DimSize[0]: scan lines
  int samples = 0;                             ///< DimSize[1]: samples per line
  DataOrder order = DataOrder::sample_fastest; ///< layout of the data file (from the image type)
  ElementType element_type = ElementType::met_short;
  bool msb = false;               ///< data stored big-endian
  std::int64_t header_size = 0;   ///< bytes skipped at the start of data_file; -1 = tail
  std::string image_type;         ///< UltrasoundImageType, as written
  ProbeGeometry geometry{};       ///< the ultrasound keys
  double offset[2] = {0.0, 0.0};  ///< Offset (line, sample) in source-RF pixels
  double spacing[2] = {1.0, 1.0}; ///< ElementSpacing (line, sample) in source-RF pixels
  double timestamp_s = 0.0;       ///< PalpaTimestamp, else Timestamp / 1000, else 0
  std::uint64_t frame_id = 0;     ///< PalpaFrameId, else 0
};

/// Parses and validates the header `mhd` (not the data). Throws MetaImageError.
[[nodiscard]] MetaHeader parse_header(const std::filesystem::path& mhd);

/// Reads an RF frame (`ElementType = MET_SHORT`, `UltrasoundImageType =
/// RF_2D`). Throws MetaImageError.
[[nodiscard]] RfFrame read_rf(const std::filesystem::path& mhd);

/// Reads a float map (`ElementType = MET_FLOAT`, `UltrasoundImageType =
/// PALPA_MAP_2D`). `nan` says whether NaN elements are accepted (see the file
/// comment). Throws MetaImageError.
[[nodiscard]] FloatMap read_float_map(const std::filesystem::path& mhd, NanPolicy nan = NanPolicy::reject);

/// Writes `frame` to `mhd` and `<stem>.raw` beside it (little-endian
/// MET_SHORT, each scan line contiguous as UsTK writes RF_2D). The image is validated with the reader's rules
/// first, so the writer never produces a file read_rf rejects. Each file is written to a temporary name and
/// renamed into place. Throws MetaImageError.
void write(const std::filesystem::path& mhd, const RfFrame& frame);

/// Writes `map` (MET_FLOAT, `UltrasoundImageType = PALPA_MAP_2D`, MetaIO
/// order: the scan-line index fastest). NaN
/// elements are written (palpa's invalid marker, read back with
/// NanPolicy::allow); ±Inf is rejected. Throws MetaImageError.
void write(const std::filesystem::path& mhd, const FloatMap& map);

} // namespace palpa::io

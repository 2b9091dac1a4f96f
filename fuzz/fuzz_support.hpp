#pragma once
/// @file
/// Helpers shared by the libFuzzer harnesses in fuzz/ (not product code).
///
/// A harness is one file that defines `LLVMFuzzerTestOneInput`; it is linked
/// either with libFuzzer (`-fsanitize=fuzzer`, clang, PALPA_FUZZ=ON) or with
/// replay_main.cpp (any compiler, a ctest test over the committed corpus and
/// regressions). A harness catches only the exception types the API under test
/// documents and checks their messages; anything else (another exception, a
/// crash, a sanitizer report, a broken invariant) ends in finding(), which
/// aborts so both libFuzzer and the replay test report it.

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <string_view>
#include <system_error>
#include <utility>

#include <unistd.h>

namespace palpa::fuzz {

/// Reports a finding on stderr and aborts (libFuzzer saves the input).
[[noreturn]] inline void finding(std::string_view harness, std::string_view what) {
  std::fprintf(stderr, "\n%.*s: FINDING: %.*s\n", static_cast<int>(harness.size()), harness.data(),
               static_cast<int>(what.size()), what.data());
  std::fflush(stderr);
  std::abort();
}

/// With PALPA_FUZZ_VERBOSE set, prints what became of an input (accepted, or
/// the error message), to check that seeds reach the paths they are meant to.
inline void note(std::string_view harness, std::string_view what) {
  static const bool verbose = std::getenv("PALPA_FUZZ_VERBOSE") != nullptr;
  if (verbose) {
    std::fprintf(stderr, "%.*s: %.*s\n", static_cast<int>(harness.size()), harness.data(),
                 static_cast<int>(what.size()), what.data());
  }
}

/// Runs `body`; an exception that escapes it is a finding (the harness has
/// already caught the documented ones).
template <class Body>
void guarded(std::string_view harness, Body&& body) {
  try {
    std::forward<Body>(body)();
  } catch (const std::exception& e) {
    finding(harness, std::string("undocumented exception escaped: ") + e.what());
  } catch (...) {
    finding(harness, "undocumented exception escaped (not a std::exception)");
  }
}

/// A scratch folder for this process (libFuzzer may run several processes),
/// created on first use and removed at normal exit. Inputs are written here,
/// so relative paths inside an input resolve inside this folder.
inline const std::filesystem::path& scratch_dir(const char* harness) {
  static const std::filesystem::path dir = [harness] {
    std::filesystem::path d = std::filesystem::temp_directory_path() /
                              (std::string("palpa-") + harness + "-" + std::to_string(::getpid()));
    std::filesystem::remove_all(d);
    std::filesystem::create_directories(d);
    return d;
  }();
  static const int registered = std::atexit([] {
    std::error_code ignored;
    std::filesystem::remove_all(dir, ignored);
  });
  (void)registered;
  return dir;
}

/// Writes `bytes` to `file` (truncating).
inline void write_file(const std::filesystem::path& file, std::string_view bytes) {
  std::ofstream out(file, std::ios::binary | std::ios::trunc);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  if (!out) {
    finding("fuzz_support", "cannot write the scratch file " + file.string());
  }
}

/// The bytes of `file` (empty if it cannot be read).
inline std::string read_file(const std::filesystem::path& file) {
  std::ifstream in(file, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

/// The input split at its first NUL byte: (before, after); `after` is empty
/// when there is no NUL.
inline std::pair<std::string_view, std::string_view> split_at_nul(const std::uint8_t* data,
                                                                  std::size_t size) {
  const std::string_view all(reinterpret_cast<const char*>(data), size);
  const std::size_t nul = all.find('\0');
  if (nul == std::string_view::npos) {
    return {all, {}};
  }
  return {all.substr(0, nul), all.substr(nul + 1)};
}

} // namespace palpa::fuzz

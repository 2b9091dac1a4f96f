// Replay driver: runs a libFuzzer harness (LLVMFuzzerTestOneInput) over files
// and folders without libFuzzer, so the same harness sources build with any
// compiler as a ctest test over the committed corpus and regressions.
//
//   <harness>_replay PATH...   each PATH a file or a folder (its regular files,
//                              recursively, sorted; names starting with '.' are
//                              skipped, so .gitkeep keeps an empty folder)
// A missing PATH is reported and skipped (a new harness may have no
// regressions yet); the empty input is always run too. A finding aborts the
// process (the harness calls fuzz::finding), which fails the test; the input
// being run is printed first so the failing file is named.
#include <algorithm>
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size);

namespace fs = std::filesystem;

namespace {

std::vector<fs::path> inputs_in(const fs::path& p) {
  std::vector<fs::path> out;
  if (fs::is_regular_file(p)) {
    out.push_back(p);
    return out;
  }
  for (const auto& e : fs::recursive_directory_iterator(p)) {
    if (e.is_regular_file() && e.path().filename().string().rfind('.', 0) != 0) {
      out.push_back(e.path());
    }
  }
  std::sort(out.begin(), out.end());
  return out;
}

void run_one(const std::string& name, const std::vector<char>& bytes) {
  std::fprintf(stderr, "replay: %s (%zu bytes)\n", name.c_str(), bytes.size());
  // LLVMFuzzerTestOneInput must not read past size: give it an exact copy.
  const std::vector<std::uint8_t> copy(bytes.begin(), bytes.end());
  (void)LLVMFuzzerTestOneInput(copy.data(), copy.size());
}

} // namespace

int main(int argc, char** argv) {
  std::vector<fs::path> files;
  for (int i = 1; i < argc; ++i) {
    const fs::path p(argv[i]);
    if (!fs::exists(p)) {
      std::printf("replay: %s does not exist, skipped\n", p.c_str());
      continue;
    }
    const auto found = inputs_in(p);
    std::printf("replay: %zu input(s) in %s\n", found.size(), p.c_str());
    files.insert(files.end(), found.begin(), found.end());
  }
  run_one("(empty input)", {});
  double slowest_s = 0.0;
  std::string slowest;
  for (const auto& f : files) {
    std::ifstream in(f, std::ios::binary);
    const std::vector<char> bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    const auto t0 = std::chrono::steady_clock::now();
    run_one(f.string(), bytes);
    const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    if (s > slowest_s) {
      slowest_s = s;
      slowest = f.string();
    }
  }
  std::printf("replay: %zu input(s) passed; slowest %.3f s (%s)\n", files.size() + 1, slowest_s,
              slowest.empty() ? "-" : slowest.c_str());
  return 0;
}

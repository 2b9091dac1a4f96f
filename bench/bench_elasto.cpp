// Elastography benchmarks: full 128 x 7680 int16 pair -> strain map, a
// 32-line x 1000-sample ROI (plain NCC and Method::robust), and the NCC kernel alone. Synthetic RF from
// tests/elasto/synthetic_rf.hpp (1 % uniform compression, 40 dB).
// Run: build/bench/bench_elasto --benchmark_repetitions=5 --benchmark_format=json
#include <benchmark/benchmark.h>

#include <limits>
#include <thread>
#include <vector>

#include "palpa/elasto/bmode.hpp"
#include "palpa/elasto/estimator.hpp"
#include "palpa/elasto/ncc_kernel.hpp"
#include "palpa/elasto/overlay.hpp"
#include "palpa/elasto/scan_convert.hpp"
#include "synthetic_rf.hpp"

namespace {
using namespace palpa::elasto;

const test::RfPair& full_pair() {
  static const test::RfPair pair = [] {
    test::SyntheticParams sp;
    sp.lines = 128;
    sp.samples = 7680;
    sp.scatterers_per_sample = 0.5;
    sp.seed = 7;
    return test::make_pair(sp, test::uniform_strain(0.01));
  }();
  return pair;
}

/// The same pair with the deeper half of the post frame replaced by unrelated
/// speckle (what motion decorrelation or noise at depth leave): those windows
/// find no peak, and their search is what costs (estimator.hpp, the seeds).
const test::RfPair& half_decorrelated_pair() {
  static const test::RfPair pair = [] {
    test::RfPair p = full_pair();
    test::SyntheticParams other;
    other.lines = p.post.lines;
    other.samples = p.post.samples;
    other.scatterers_per_sample = 0.5;
    other.seed = 99;
    const test::RfPair noise = test::make_pair(other, test::uniform_strain(0.0));
    for (int u = 0; u < p.post.lines; ++u) {
      for (int v = p.post.samples / 2; v < p.post.samples; ++v) {
        p.post.at(u, v) = noise.post.at(u, v);
      }
    }
    return p;
  }();
  return pair;
}

void run(benchmark::State& state, const Region* roi, bool two_pass, double prestretch,
         Method method = Method::plain, const test::RfPair& pair = full_pair()) {
  EstimatorParams p;
  p.method = method;
  Workspace ws(p, pair.pre.geometry, pair.pre.lines, pair.pre.samples);
  const Region r = roi != nullptr ? *roi : full_region(ws);
  for (auto _ : state) {
    const Status s = two_pass ? estimate_two_pass(p, ws, pair.pre, pair.post, r)
                              : estimate(p, ws, pair.pre, pair.post, r, prestretch);
    benchmark::DoNotOptimize(s);
    benchmark::DoNotOptimize(ws.strain.data.data());
  }
  state.counters["valid_fraction"] = [&] {
    std::size_t n = 0;
    for (const float v : ws.strain.data) {
      n += v == v ? 1u : 0u;
    }
    return static_cast<double>(n) / static_cast<double>(ws.strain.size());
  }();
  state.counters["mean_strain"] = mean_valid(ws.strain);
}

void BM_StrainFullFrameTwoPass(benchmark::State& state) {
  run(state, nullptr, true, 0.0);
}
void BM_StrainFullFrameSinglePass(benchmark::State& state) {
  run(state, nullptr, false, 0.0);
}
void BM_StrainFullFramePrestretched(benchmark::State& state) {
  run(state, nullptr, false, 0.01);
}
void BM_StrainFullFrameHalfDecorrelated(benchmark::State& state) {
  run(state, nullptr, false, 0.01, Method::plain, half_decorrelated_pair());
}
void BM_StrainRoi32x1000TwoPass(benchmark::State& state) {
  const Region roi{48, 32, 3000, 1000};
  run(state, &roi, true, 0.0);
}
void BM_StrainRoi32x1000Prestretched(benchmark::State& state) {
  const Region roi{48, 32, 3000, 1000};
  run(state, &roi, false, 0.01);
}

// Method::robust (robust.hpp): lateral search, NCC against the shifted and stretched post
// line, IRLS regularisation, strain. Single thread.
void BM_RobustFullFrameTwoPass(benchmark::State& state) {
  run(state, nullptr, true, 0.0, Method::robust);
}
void BM_RobustRoi32x1000TwoPass(benchmark::State& state) {
  const Region roi{48, 32, 3000, 1000};
  run(state, &roi, true, 0.0, Method::robust);
}

// Two threads, each on half of the scan lines with its own workspace (the split a runtime
// layer would make; the library itself owns no thread). Coarse pass once, then the halves.
void BM_StrainFullFrameTwoThreads(benchmark::State& state) {
  const auto& pair = full_pair();
  const EstimatorParams p;
  Workspace ws_a(p, pair.pre.geometry, pair.pre.lines, pair.pre.samples);
  Workspace ws_b(p, pair.pre.geometry, pair.pre.lines, pair.pre.samples);
  const int half = pair.pre.lines / 2;
  const Region a{0, half, 0, pair.pre.samples};
  const Region b{half, pair.pre.lines - half, 0, pair.pre.samples};
  for (auto _ : state) {
    double eps_s = 0.0;
    (void)estimate_two_pass(p, ws_a, pair.pre, pair.post, Region{half - 2, 4, 0, pair.pre.samples}, &eps_s);
    std::thread t([&] { (void)estimate(p, ws_b, pair.pre, pair.post, b, eps_s); });
    const Status s = estimate(p, ws_a, pair.pre, pair.post, a, eps_s);
    t.join();
    benchmark::DoNotOptimize(s);
  }
  state.counters["mean_strain_half_a"] = mean_valid(ws_a.strain);
}

void BM_NccKernel8Lags(benchmark::State& state) {
  const int n = static_cast<int>(state.range(0));
  std::vector<float> x(static_cast<std::size_t>(n)), y(static_cast<std::size_t>(n + 8));
  for (std::size_t i = 0; i < y.size(); ++i) {
    y[i] = static_cast<float>((i * 37) % 101) - 50.0f;
    if (i < x.size()) {
      x[i] = static_cast<float>((i * 53) % 97) - 48.0f;
    }
  }
  float out[8];
  for (auto _ : state) {
    cross_correlate_block8(x.data(), y.data(), n, out);
    benchmark::DoNotOptimize(out);
    benchmark::ClobberMemory();
  }
}

// B-mode (FFTW envelope, log compression) plus scan conversion of a full convex frame.
void BM_BmodeScanConvert(benchmark::State& state) {
  const auto& pair = full_pair();
  const BmodeParams bp;
  BmodeWorkspace ws(bp, pair.pre.geometry, pair.pre.lines, pair.pre.samples);
  ScanConverter sc(ScanConvertParams{}, pair.pre.geometry, pair.pre.lines, pair.pre.samples, ws.image);
  std::vector<float> cart(static_cast<std::size_t>(sc.width()) * static_cast<std::size_t>(sc.height()));
  for (auto _ : state) {
    bool ok = compute_bmode(bp, ws, pair.pre);
    ok = ok && sc.apply(ws.image, 0.0f, cart.data(), cart.size());
    benchmark::DoNotOptimize(ok);
    benchmark::DoNotOptimize(cart.data());
  }
  state.counters["width_px"] = sc.width();
  state.counters["height_px"] = sc.height();
}

// B-mode + scan conversion + strain scan conversion + colour overlay.
void BM_BmodeStrainOverlay(benchmark::State& state) {
  const auto& pair = full_pair();
  const BmodeParams bp;
  BmodeWorkspace ws(bp, pair.pre.geometry, pair.pre.lines, pair.pre.samples);
  const EstimatorParams p;
  Workspace ews(p, pair.pre.geometry, pair.pre.lines, pair.pre.samples);
  (void)estimate(p, ews, pair.pre, pair.post, 0.01);
  ScanConverter sc(ScanConvertParams{}, pair.pre.geometry, pair.pre.lines, pair.pre.samples, ws.image);
  ScanConverter ssc(ScanConvertParams{}, pair.pre.geometry, pair.pre.lines, pair.pre.samples, ews.strain);
  const auto n = static_cast<std::size_t>(sc.width()) * static_cast<std::size_t>(sc.height());
  std::vector<float> cart(n), strain(n);
  OverlayRenderer r(OverlayParams{}, sc.width(), sc.height());
  for (auto _ : state) {
    bool ok = compute_bmode(bp, ws, pair.pre);
    ok = ok && sc.apply(ws.image, 0.0f, cart.data(), n);
    ok = ok && ssc.apply(ews.strain, std::numeric_limits<float>::quiet_NaN(), strain.data(), n);
    ok = ok && r.render(cart.data(), strain.data(), n);
    benchmark::DoNotOptimize(ok);
  }
}

BENCHMARK(BM_BmodeScanConvert)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_BmodeStrainOverlay)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_StrainFullFrameTwoPass)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_StrainFullFrameSinglePass)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_StrainFullFramePrestretched)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_StrainFullFrameHalfDecorrelated)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_StrainRoi32x1000TwoPass)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_StrainRoi32x1000Prestretched)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_RobustFullFrameTwoPass)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_RobustRoi32x1000TwoPass)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_StrainFullFrameTwoThreads)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_NccKernel8Lags)->Arg(104);
} // namespace

// Benchmarks of the simulated world (issue 3): FEM contact re-solve on the
// default mesh, per-tick force lookup, RF frame synthesis.
// Run: build/bench/bench_sim --benchmark_repetitions=5 --benchmark_format=json
#include <benchmark/benchmark.h>

#include <string>
#include <vector>

#include "palpa/runtime/session_config.hpp"
#include "palpa/runtime/sim_world.hpp"
#include "palpa/sim/contact.hpp"
#include "palpa/sim/rf.hpp"
#include "palpa/sim/scenario.hpp"

namespace {

using namespace palpa::sim;

Eigen::Isometry3d probe_pose(double indentation_m) {
  Eigen::Isometry3d ph_M_cp = Eigen::Isometry3d::Identity();
  ph_M_cp.translation() = Eigen::Vector3d(0.0, indentation_m, 0.0);
  return ph_M_cp;
}

// A re-solve after the probe moved laterally (same mesh size): refill,
// refactorise, condense, contact events. This is the per-re-solve cost.
void BM_FemContactResolve(benchmark::State& state) {
  const Scenario sc{};
  ContactSolver solver(sc.probe, sc.fem);
  ContactSolution s;
  solver.solve(sc.phantom, probe_pose(0.0), s);
  Eigen::Isometry3d pose = probe_pose(0.0);
  bool left = false;
  for (auto _ : state) {
    left = !left;
    pose.translation().x() = left ? -0.002 : 0.002;
    solver.solve(sc.phantom, pose, s);
    benchmark::DoNotOptimize(s.d_start_m.data());
  }
  state.counters["dofs"] = s.mesh.dofs();
  state.counters["candidates"] = static_cast<double>(s.candidate_dof.size());
}
BENCHMARK(BM_FemContactResolve)->Unit(benchmark::kMillisecond);

// The first solve of a mesh size (pattern, assembly map, symbolic factor too).
void BM_FemContactFirstSolve(benchmark::State& state) {
  Scenario sc{};
  sc.fem.element_size_m = 1e-6 * static_cast<double>(state.range(0));
  ContactSolution s;
  for (auto _ : state) {
    solve_contact(sc.phantom, sc.probe, sc.fem, probe_pose(0.0), s);
    benchmark::DoNotOptimize(s.d_start_m.data());
  }
}
BENCHMARK(BM_FemContactFirstSolve)->Arg(2000)->Arg(2500)->Unit(benchmark::kMillisecond);

void BM_ForceLookup(benchmark::State& state) {
  const Scenario sc{};
  ContactSolution s;
  solve_contact(sc.phantom, sc.probe, sc.fem, probe_pose(0.0), s);
  double d = 0.0;
  for (auto _ : state) {
    d = d > 0.008 ? 0.0 : d + 1e-6; // a new indentation every tick
    benchmark::DoNotOptimize(s.force_N(d));
  }
}
BENCHMARK(BM_ForceLookup)->Unit(benchmark::kNanosecond);

// One 128 x 7680 RF frame of the default scenario, deformed at 4 mm.
void BM_RfFrameSynthesis(benchmark::State& state) {
  const Scenario sc{};
  ContactSolution s;
  solve_contact(sc.phantom, sc.probe, sc.fem, probe_pose(0.0), s);
  RfSimulator sim(sc);
  auto frame = sim.make_frame();
  std::uint64_t id = 0;
  for (auto _ : state) {
    const bool ok = sim.synthesize(s, probe_pose(0.004), 0.025 * static_cast<double>(id), id, frame);
    ++id;
    benchmark::DoNotOptimize(ok);
    benchmark::DoNotOptimize(frame.data.data());
  }
  state.counters["scatterers"] = static_cast<double>(sim.last_frame_scatterers());
}
BENCHMARK(BM_RfFrameSynthesis)->Unit(benchmark::kMillisecond);

/// The paper run's world (scenarios/paper.yaml: 128 x 5120 samples, its
/// phantom and slab), the frame `palpa sim` synthesises 40 times a second.
Scenario paper_scenario() {
  return load_scenario(std::string(PALPA_SOURCE_DIR) + "/scenarios/paper.yaml",
                       palpa::runtime::session_sections());
}

// One 128 x 5120 frame of the paper scenario, deformed at 4 mm (issue 16 item 3: <= 10 ms).
void BM_RfFramePaper(benchmark::State& state) {
  const Scenario sc = paper_scenario();
  ContactSolution s;
  solve_contact(sc.phantom, sc.probe, sc.fem, probe_pose(0.0), s);
  RfSimulator sim(sc);
  auto frame = sim.make_frame();
  std::uint64_t id = 0;
  for (auto _ : state) {
    // The palpation: a new indentation every frame.
    const double d = 0.004 + 0.0005 * static_cast<double>(id % 8);
    const bool ok = sim.synthesize(s, probe_pose(d), 0.025 * static_cast<double>(id), id, frame);
    ++id;
    benchmark::DoNotOptimize(ok);
    benchmark::DoNotOptimize(frame.data.data());
  }
  state.counters["cells_realised"] = static_cast<double>(sim.cells_realised());
  state.counters["scatterers"] = static_cast<double>(sim.last_frame_scatterers());
}
BENCHMARK(BM_RfFramePaper)->Unit(benchmark::kMillisecond);

// The same frame with the probe where the paper's teleoperation takes it
// (15 mm lateral, tilted 0.15 rad in-plane): the field's cells were sorted
// for the initial pose, so their echoes land elsewhere on the grid.
void BM_RfFramePaperMoved(benchmark::State& state) {
  const Scenario sc = paper_scenario();
  RfSimulator sim(sc);
  Eigen::Isometry3d pose = probe_pose(0.0);
  pose.linear() = Eigen::AngleAxisd(0.15, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  pose.translation().x() = 0.015;
  ContactSolution s;
  solve_contact(sc.phantom, sc.probe, sc.fem, pose, s);
  auto frame = sim.make_frame();
  std::uint64_t id = 0;
  for (auto _ : state) {
    Eigen::Isometry3d p = pose;
    p.translation().y() = 0.004 + 0.0005 * static_cast<double>(id % 8);
    const bool ok = sim.synthesize(s, p, 0.025 * static_cast<double>(id), id, frame);
    ++id;
    benchmark::DoNotOptimize(ok);
    benchmark::DoNotOptimize(frame.data.data());
  }
  state.counters["scatterers"] = static_cast<double>(sim.last_frame_scatterers());
}
BENCHMARK(BM_RfFramePaperMoved)->Unit(benchmark::kMillisecond);

// The same frame split over two threads (rf.threads = 2, runtime::RfPartSplit:
// the caller and a helper, each one part of the frame): wall time per frame,
// the other core free.
void BM_RfFramePaperTwoThreads(benchmark::State& state) {
  const Scenario sc = paper_scenario();
  ContactSolution s;
  solve_contact(sc.phantom, sc.probe, sc.fem, probe_pose(0.0), s);
  RfSimulator sim(sc);
  palpa::runtime::RfPartSplit split;
  auto frame = sim.make_frame();
  std::uint64_t id = 0;
  for (auto _ : state) {
    const double d = 0.004 + 0.0005 * static_cast<double>(id % 8);
    const bool ok = sim.prepare_frame(s, probe_pose(d), 0.025 * static_cast<double>(id), id, frame);
    split.run(sim, frame);
    ++id;
    benchmark::DoNotOptimize(ok);
    benchmark::DoNotOptimize(frame.data.data());
  }
  state.counters["scatterers"] = static_cast<double>(sim.last_frame_scatterers());
}
BENCHMARK(BM_RfFramePaperTwoThreads)->Unit(benchmark::kMillisecond)->UseRealTime();

// The same frame without tissue deformation (rigid phantom, no FEM field).
void BM_RfFrameRigid(benchmark::State& state) {
  const Scenario sc{};
  const ContactSolution none;
  RfSimulator sim(sc);
  auto frame = sim.make_frame();
  std::uint64_t id = 0;
  for (auto _ : state) {
    const bool ok = sim.synthesize(none, probe_pose(0.004), 0.0, id++, frame);
    benchmark::DoNotOptimize(ok);
    benchmark::DoNotOptimize(frame.data.data());
  }
}
BENCHMARK(BM_RfFrameRigid)->Unit(benchmark::kMillisecond);

// The same frame without scatterers: the fixed cost (clear, FIR, noise, int16).
void BM_RfFrameFixedCost(benchmark::State& state) {
  const Scenario sc{};
  ContactSolution s;
  RfSimulator sim(sc);
  sim.set_scatterers(Scatterers{});
  auto frame = sim.make_frame();
  std::uint64_t id = 0;
  for (auto _ : state) {
    const bool ok = sim.synthesize(s, probe_pose(0.004), 0.0, id++, frame);
    benchmark::DoNotOptimize(ok);
    benchmark::DoNotOptimize(frame.data.data());
  }
}
BENCHMARK(BM_RfFrameFixedCost)->Unit(benchmark::kMillisecond);

} // namespace

// Step the generated agent a_1 (spec/a1.spec, compiled by spec-compile --target cpp into
// a_1_agent.hpp) against devices of your own, in C++: no Python, no simulator. A real robot's
// drivers would sit where IdealArm is; this arm is ideal (its encoders read what was commanded).
// The cameras are idle under the position behaviour (nothing it runs reads them), so the header's
// Devices has no camera to implement.
//
// It needs the arm's kinematic model as Pinocchio's text archive (written once from the arm's MJCF,
// docs/embedding.md): step_agent irp6.archive [SECONDS]
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <memory>
#include <sstream>
#include <string>

#include "a_1_agent.hpp"
#include "easpec/model_io.hpp"

namespace ops = easpec::ops;

/// A real effector's device: write_irp6 takes the motor positions commanded, read_irp6 gives the
/// encoders (motor shaft positions). This one reaches every command at once.
class IdealArm : public easpec::a_1::Devices {
 public:
  ops::VecX m;
  long commands = 0;

  void write_irp6(const ops::VecX& m_desired) override {
    m = m_desired;
    ++commands;
  }
  ops::VecX read_irp6() override { return m; }
};

int main(int argc, char** argv) {
  if (argc < 2) {
    std::fprintf(stderr, "usage: step_agent MODEL.archive [SECONDS]\n");
    return 2;
  }
  std::ifstream file(argv[1]);
  if (!file) {
    std::fprintf(stderr, "step_agent: cannot read %s\n", argv[1]);
    return 2;
  }
  std::stringstream archive;
  archive << file.rdbuf();
  const std::int64_t until_us = static_cast<std::int64_t>((argc > 2 ? std::atof(argv[2]) : 6.0) * 1e6);
  // the kinematic model the spec's load_kinematic_model("irp6") loads; its end-effector frame "E"
  easpec::host::KinematicModels models = {
      {"irp6", std::make_shared<ops::KinematicModel>(ops::model_from_archive(archive.str()), "E")}};

  const auto e = easpec::a_1::Agent::initial_e_1_1(models);
  IdealArm arm;
  arm.m = (e.gear.array() * e.Theta_p.array() + e.offset.array()).matrix();  // where e_{1,1} thinks it is
  easpec::a_1::Agent agent(arm, "position", models);
  while (agent.time_us() < until_us) agent.tick();  // controller time, as fast as the machine runs

  const auto& c = agent.c_1.memory;
  const ops::Pose goal = c.trajectory.back();
  const ops::Pose reached = ops::forward_kinematics(*e.model, ops::motors_to_joints(arm.m, e.gear, e.offset));
  const double error = (reached.block<3, 1>(0, 3) - goal.block<3, 1>(0, 3)).norm();
  std::printf("%ld motor commands, waypoint %lld, final distance to the last waypoint %.3f mm\n", arm.commands,
              static_cast<long long>(c.k), error * 1000);
  std::printf("final motor positions:");
  for (Eigen::Index i = 0; i < arm.m.size(); ++i) std::printf(" %.17g", arm.m[i]);
  std::printf("\n");
  for (const auto& [line, n] : agent.fallbacks) std::printf("fell back at %s: %lld\n", line.c_str(), static_cast<long long>(n));
  for (const auto& v : agent.invariants) {  // the spec's invariants of the steps run, checked after each
    std::printf("invariant %s (%s): %lld checks, %lld violations", v.name.c_str(), v.where.c_str(),
                static_cast<long long>(v.checks), static_cast<long long>(v.violations));
    if (v.first_violation_us >= 0) std::printf(", the first at %.6f s", v.first_violation_us * 1e-6);
    std::printf("\n");
  }
  return error < 1e-3 ? 0 : 1;
}

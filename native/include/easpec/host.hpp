// What the C++ host that spec-compile --target cpp writes per agent (AGENT_agent.hpp) is made of:
// the buffers of its elements (an input's value with its times and history, an output's value
// with its time and origin), transport between them (runtime/element_state.py:receive), and its
// plan as data (runtime/plan.py: the elements' clocks, the links, what runs in each mode). No
// Python: a program includes the header, implements the agent's Devices and steps the Agent.
#pragma once

#include <cstdint>
#include <deque>
#include <initializer_list>
#include <limits>
#include <map>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include <pinocchio/math.hpp>

#include "easpec/step.hpp"

namespace easpec {
namespace host {

/// No tick: an idle element's next one, and next_event_us() when nothing is due ever.
inline constexpr std::int64_t NEVER = std::int64_t(1) << 62;

/// An input buffer: its value (none: none yet, or a none sent), when it was produced and the
/// time of the oldest reading behind it (-1: never), whether it arrived since the element's last
/// step, and, when the spec declares one, its history by origin (``history_us`` back).
template <class V>
struct Input {
  std::optional<V> value;
  std::int64_t produced_us = -1;
  std::int64_t origin_us = -1;
  bool fresh = false;
  std::int64_t history_us = -1;  // -1: it keeps no history
  std::deque<std::pair<std::int64_t, std::optional<V>>> history;

  /// What a step is told of it (gen::InputTime): its times, and ``at`` over its history.
  gen::InputTime<V> time() const {
    gen::InputTime<V> t;
    t.produced_us = produced_us;
    t.origin_us = origin_us;
    t.fresh = fresh;
    t.lookup = [this](std::int64_t origin) { return gen::value_at(history, origin); };
    return t;
  }
};

/// An output buffer: the value its element last committed (none before), when, and the time of
/// the oldest reading behind it (-1: never committed).
template <class V>
struct Output {
  std::optional<V> value;
  std::int64_t time_us = -1;
  std::int64_t origin_us = -1;
};

/// Transport (between steps): a producer's output reaches a consumer's input
/// (runtime/element_state.py:ElementState.receive).
template <class A, class B>
void receive(Input<A>& in, const Output<B>& out, std::int64_t now_us) {
  in.value = gen::as<std::optional<A>>(out.value);
  in.produced_us = out.time_us;
  in.origin_us = out.origin_us;
  if (out.time_us < 0) return;  // the producer has produced nothing yet
  in.fresh = true;
  if (in.history_us >= 0) {
    in.history.emplace_back(out.origin_us, in.value);
    while (in.history.size() > 1 && in.history.front().first < now_us - in.history_us) in.history.pop_front();
  }
}

/// What a step at ``now_us`` is given of an input (the scheduler's snapshot at i): its value, or
/// none when it is older than its limit ``max_age_us`` (-1: none), counted in ``stale``.
template <class V>
std::optional<V> snapshot(const Input<V>& in, std::int64_t now_us, std::int64_t max_age_us, std::int64_t& stale) {
  if (max_age_us >= 0 && in.value.has_value() && now_us - in.produced_us > max_age_us) {
    ++stale;
    return std::nullopt;
  }
  return in.value;
}

/// An output's origin: the oldest origin (>= 0) of the inputs its value depends on, else now.
inline std::int64_t oldest(std::int64_t now_us, std::initializer_list<std::int64_t> origins) {
  std::int64_t found = now_us;
  for (std::int64_t t : origins)
    if (0 <= t && t < found) found = t;
  return found;
}

// ---- the plan, as data (runtime/plan.py) --------------------------------------------------------
/// An element: its slot and symbol, its kind, its clock (phase + k * period, microseconds).
struct ElementPlan {
  const char* slot;
  const char* symbol;
  const char* kind;
  std::int64_t period_us;
  std::int64_t phase_us;
};
/// A link from a producer's output buffer to a consumer's input buffer (element indices).
struct LinkPlan {
  int producer;
  const char* producer_buffer;
  int consumer;
  const char* consumer_buffer;
};
/// What runs while control subsystem ``control`` (index; -1: an agent without behaviours) runs
/// behaviour or task ``name``: the others are idle.
struct ModePlan {
  int control;
  const char* name;
  std::vector<int> runs;
};
/// The step of an element under a behaviour ("": all its functions): the step methods computing
/// it (the fused one), the outputs it writes for i+1, the inputs it reads.
struct StepPlan {
  int element;
  const char* behaviour;
  std::vector<const char*> methods;
  std::vector<const char*> outputs;
  std::vector<const char*> reads;
};

/// How often each ?? of the spec fell back, by its spec line (runtime/agent.py:FallbackCounter).
using FallbackCounter = std::map<std::string, std::int64_t>;

/// The ?? sites a step fell back at, counted by spec line as StepContext.fell_back counts them (a
/// value shared by several lines of a fused step: each line).
inline void count(FallbackCounter& counter, const gen::Fallbacks& fell_back,
                  const std::vector<std::vector<const char*>>& sites) {
  for (int site : fell_back.hit)
    for (const char* line : sites[static_cast<std::size_t>(site)]) ++counter[line];
}

// ---- the invariants of the steps it runs (harness/monitor.py's counts) ---------------------------
/// One invariant of one element, counted as the Python monitor counts it: ``name`` is
/// ``element.invariant``, ``where`` its spec line; ``checks`` the steps of which it was required (its
/// assumption held), ``violations`` those it did not hold of (or whose evaluation threw), and the
/// time of the first (-1: none).
struct InvariantCount {
  std::string name;
  std::string where;
  std::int64_t checks = 0;
  std::int64_t violations = 0;
  std::int64_t first_violation_us = -1;
};
using InvariantTable = std::vector<InvariantCount>;

/// Counts one step's verdict of an invariant (``row``: its entry; -1: not required under the
/// behaviour run): ``evaluate()`` gives none (its assumption does not hold: not checked), or whether
/// it holds; one that throws is a violation, as an invariant that raises is in Python.
template <class F>
inline void tally(InvariantTable& table, int row, F&& evaluate, std::int64_t now_us) {
  if (row < 0) return;
  std::optional<bool> holds;
  try {
    holds = evaluate();
  } catch (const std::exception&) {
    holds = false;
  }
  if (!holds) return;
  InvariantCount& c = table[static_cast<std::size_t>(row)];
  ++c.checks;
  if (*holds) return;
  ++c.violations;
  if (c.first_violation_us < 0) c.first_violation_us = now_us;
}

// ---- what initial values need from outside the steps ----------------------------------------------
/// The kinematic models the spec's load_kinematic_model(name) loads, by name: the program gives
/// them (e.g. ops::model_from_archive of the archive pin.Model.saveToString() wrote).
using KinematicModels = std::map<std::string, std::shared_ptr<ops::KinematicModel>>;

/// load_kinematic_model(name), from the models the program gave.
inline std::shared_ptr<ops::KinematicModel> kinematic_model(const KinematicModels& models, const std::string& name) {
  auto found = models.find(name);
  if (found == models.end() || !found->second)
    throw std::invalid_argument("no kinematic model '" + name + "' given to the agent (the spec's load_kinematic_model(\"" +
                                name + "\"))");
  return found->second;
}

/// runtime/ops/geometry.py:pose: a translation and roll-pitch-yaw angles (extrinsic x, y, z), the
/// rotation Pinocchio's rpyToMatrix (the function the Python twin calls).
inline ops::Pose pose(double x, double y, double z, double roll, double pitch, double yaw) {
  ops::Pose t = ops::Pose::Identity();
  t.topLeftCorner<3, 3>() = pinocchio::rpy::rpyToMatrix(roll, pitch, yaw);
  t(0, 3) = x;
  t(1, 3) = y;
  t(2, 3) = z;
  return t;
}

/// runtime/ops/vision.py:plane_in_camera: the plane z_0 = height of the base frame in the
/// coordinates of a camera at ``camera`` (n, d with |n| = 1: n . p = d); its ValueErrors.
inline ops::VecX plane_in_camera(const ops::Pose& camera, double height) {
  if (!camera.allFinite() || !std::isfinite(height))
    throw std::invalid_argument("camera_pose and height must be finite");
  const double row[3] = {camera(2, 0), camera(2, 1), camera(2, 2)};
  const double norm = std::sqrt(ops::blas::dot(3, row, 1, row, 1));
  if (norm == 0.0) throw std::invalid_argument("camera_pose has a degenerate rotation");
  return gen::vector({row[0] / norm, row[1] / norm, row[2] / norm, (height - camera(2, 3)) / norm});
}

}  // namespace host
}  // namespace easpec

#include "sim/pusht.h"

#include <chipmunk/chipmunk.h>

#include <boost/geometry.hpp>
#include <boost/geometry/geometries/point_xy.hpp>
#include <boost/geometry/geometries/polygon.hpp>
#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <mutex>
#include <vector>

#include "sim/numpy_random.h"
#include "util/error.h"

namespace vlaf::sim {

namespace bg = boost::geometry;
using C = PushTConstants;

namespace {

// The T in its body frame, as gym-pusht's add_tee builds it (scale 30, length 4).
constexpr double kL = 4 * C::kScale, kS = C::kScale;
const std::array<std::array<cv::Point2d, 4>, 2> kLocalT = {{
    {{{-kL / 2, kS}, {kL / 2, kS}, {kL / 2, 0}, {-kL / 2, 0}}},    // bar
    {{{-kS / 2, kS}, {-kS / 2, kL}, {kS / 2, kL}, {kS / 2, kS}}},  // stem
}};

using BgPoint = bg::model::d2::point_xy<double>;
using BgPolygon = bg::model::polygon<BgPoint>;

// Debian builds Chipmunk with assertions on, and its first cpSpaceNew() printf()s a banner to
// stdout, where only what the user asked for belongs: the first space is made with stdout
// pointing at /dev/null.
cpSpace* NewSpace() {
  static std::once_flag banner;
  cpSpace* space = nullptr;
  std::call_once(banner, [&] {
    std::fflush(stdout);
    const int saved = ::dup(STDOUT_FILENO), null = ::open("/dev/null", O_WRONLY);
    if (saved >= 0 && null >= 0) ::dup2(null, STDOUT_FILENO);
    space = cpSpaceNew();
    std::fflush(stdout);
    if (saved >= 0 && null >= 0) ::dup2(saved, STDOUT_FILENO);
    if (saved >= 0) ::close(saved);
    if (null >= 0) ::close(null);
  });
  return space != nullptr ? space : cpSpaceNew();
}

void RequireFinite(std::initializer_list<double> values, const char* what) {
  for (double v : values) {
    // Chipmunk asserts (aborts) on non-finite positions; say what was wrong instead.
    if (!std::isfinite(v)) Fail("PushT: {} has a non-finite value ({})", what, v);
  }
}

BgPolygon ToBoost(const std::array<cv::Point2d, 4>& q) {
  BgPolygon p;
  for (const auto& v : q) bg::append(p.outer(), BgPoint(v.x, v.y));
  bg::append(p.outer(), BgPoint(q[0].x, q[0].y));
  bg::correct(p);  // orientation as Boost expects, whatever the winding
  return p;
}

}  // namespace

std::array<std::array<cv::Point2d, 4>, 2> PushTPolygons(double x, double y, double angle) {
  const double c = std::cos(angle), s = std::sin(angle);
  std::array<std::array<cv::Point2d, 4>, 2> out;
  for (size_t k = 0; k < 2; ++k) {
    for (size_t i = 0; i < 4; ++i) {
      const cv::Point2d& v = kLocalT[k][i];
      out[k][i] = {x + c * v.x - s * v.y, y + s * v.x + c * v.y};
    }
  }
  return out;
}

double PushTCoverage(double block_x, double block_y, double block_angle) {
  // The two shapes of a T share only an edge, so the area of (goal T) ∩ (block T) is the sum of
  // the four pairwise intersections; gym-pusht gets the same from shapely's MultiPolygon.
  static const auto goal = PushTPolygons(C::kGoalX, C::kGoalY, C::kGoalAngle);
  const auto block = PushTPolygons(block_x, block_y, block_angle);
  double area = 0;
  for (const auto& g : goal) {
    for (const auto& b : block) {
      std::vector<BgPolygon> parts;
      bg::intersection(ToBoost(g), ToBoost(b), parts);
      for (const auto& p : parts) area += bg::area(p);
    }
  }
  return std::clamp(area / (kL * kS + kS * (kL - kS)), 0.0, 1.0);
}

double PushTReward(double coverage) { return std::clamp(coverage / C::kSuccessCoverage, 0.0, 1.0); }

struct PushTEnv::World {
  cpSpace* space = nullptr;
  cpBody* agent = nullptr;
  cpBody* block = nullptr;
  std::vector<cpShape*> shapes;

  // gym-pusht's _setup(): a fresh space with walls, the agent at (256, 400) and the T at
  // (256, 300), angle 0.
  World() {
    space = NewSpace();
    cpSpaceSetGravity(space, cpvzero);
    cpSpaceSetDamping(space, 0.0);  // a body keeps 0^dt of its velocity: it stops when unpushed
    cpBody* ground = cpSpaceGetStaticBody(space);
    const cpVect walls[4][2] = {{{5, 506}, {5, 5}}, {{5, 5}, {506, 5}}, {{506, 5}, {506, 506}}, {{5, 506}, {506, 506}}};
    for (const auto& w : walls) Add(cpSegmentShapeNew(ground, w[0], w[1], C::kWallRadius));
    agent = cpSpaceAddBody(space, cpBodyNewKinematic());
    cpBodySetPosition(agent, cpv(256, 400));
    Add(cpCircleShapeNew(agent, C::kAgentRadius, cpvzero));
    // gym-pusht's moment is moment_for_poly of the bar, twice (the stem's term reuses the bar's
    // vertices): kept, since the demonstrations were recorded with it.
    cpVect bar[4], stem[4];
    for (int i = 0; i < 4; ++i) {
      bar[i] = cpv(kLocalT[0][i].x, kLocalT[0][i].y);
      stem[i] = cpv(kLocalT[1][i].x, kLocalT[1][i].y);
    }
    const double moment = 2 * cpMomentForPoly(1.0, 4, bar, cpvzero, 0.0);
    block = cpSpaceAddBody(space, cpBodyNew(1.0, moment));
    Add(cpPolyShapeNew(block, 4, bar, cpTransformIdentity, 0.0));
    Add(cpPolyShapeNew(block, 4, stem, cpTransformIdentity, 0.0));
    // The unweighted mean of the two shapes' centroids, (0, 45), as gym-pusht sets it (the
    // area-weighted centroid would be (0, 40.7)).
    cpBodySetCenterOfGravity(block, cpvmult(cpvadd(cpv(0, kS / 2), cpv(0, (kS + kL) / 2)), 0.5));
    cpBodySetPosition(block, cpv(256, 300));
  }
  ~World() {
    for (cpShape* s : shapes) cpSpaceRemoveShape(space, s), cpShapeFree(s);
    for (cpBody* b : {agent, block}) cpSpaceRemoveBody(space, b), cpBodyFree(b);
    cpSpaceFree(space);
  }
  void Add(cpShape* s) { shapes.push_back(cpSpaceAddShape(space, s)); }
};

PushTEnv::PushTEnv() : world_(std::make_unique<World>()) {}
PushTEnv::~PushTEnv() = default;

void PushTEnv::Reset(uint32_t seed) {
  world_ = std::make_unique<World>();
  NumpyRandomState rs(seed);
  const double ax = static_cast<double>(rs.RandInt(50, 450)), ay = static_cast<double>(rs.RandInt(50, 450));
  const double bx = static_cast<double>(rs.RandInt(100, 400)), by = static_cast<double>(rs.RandInt(100, 400));
  const double angle = rs.Randn() * 2 * M_PI - M_PI;
  cpBodySetPosition(world_->agent, cpv(ax, ay));
  cpBodySetPosition(world_->block, cpv(bx, by));
  cpBodySetAngle(world_->block, angle);
  cpSpaceStep(world_->space, C::kDt);
  steps_ = 0;
}

void PushTEnv::SetState(const PushTState& s, double agent_vx, double agent_vy) {
  RequireFinite({s.agent_x, s.agent_y, s.block_x, s.block_y, s.block_angle, agent_vx, agent_vy}, "the state");
  world_ = std::make_unique<World>();
  cpBodySetPosition(world_->agent, cpv(s.agent_x, s.agent_y));
  cpBodySetVelocity(world_->agent, cpv(agent_vx, agent_vy));
  cpBodySetAngle(world_->block, s.block_angle);
  cpBodySetPosition(world_->block, cpv(s.block_x, s.block_y));
  // The space caches shape positions at each step; refresh them so the first step collides
  // against the state just set.
  cpSpaceReindexShapesForBody(world_->space, world_->block);
  cpSpaceReindexShapesForBody(world_->space, world_->agent);
  steps_ = 0;
}

double PushTEnv::Step(double ax, double ay) {
  RequireFinite({ax, ay}, "the action");
  for (int i = 0; i < C::kSubsteps; ++i) {
    const cpVect p = cpBodyGetPosition(world_->agent), v = cpBodyGetVelocity(world_->agent);
    const cpVect acc = cpvadd(cpvmult(cpvsub(cpv(ax, ay), p), C::kKp), cpvmult(cpvneg(v), C::kKv));
    cpBodySetVelocity(world_->agent, cpvadd(v, cpvmult(acc, C::kDt)));
    cpSpaceStep(world_->space, C::kDt);
  }
  ++steps_;
  return coverage();
}

PushTState PushTEnv::state() const {
  const cpVect a = cpBodyGetPosition(world_->agent), b = cpBodyGetPosition(world_->block);
  return {a.x, a.y, b.x, b.y, cpBodyGetAngle(world_->block)};
}

std::vector<float> PushTEnv::Proprio() const {
  const PushTState s = state();
  // gym-pusht's state observation wraps the angle into [0, 2pi), and so does the replay buffer.
  const double angle = s.block_angle - 2 * M_PI * std::floor(s.block_angle / (2 * M_PI));
  return {static_cast<float>(s.agent_x), static_cast<float>(s.agent_y), static_cast<float>(s.block_x),
          static_cast<float>(s.block_y), static_cast<float>(angle)};
}

std::array<double, 2> PushTEnv::agent_velocity() const {
  const cpVect v = cpBodyGetVelocity(world_->agent);
  return {v.x, v.y};
}

double PushTEnv::coverage() const {
  const PushTState s = state();
  return PushTCoverage(s.block_x, s.block_y, s.block_angle);
}

}  // namespace vlaf::sim

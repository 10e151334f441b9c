// Pinocchio's C++ on the same arm model and the same joint states as
// mocas's model benchmark (host/examples/model_speed.rs), printing the time
// per call of CRBA, RNEA and the TCP frame Jacobian.
//
// Models, read from mocas's shipped descriptions (host/robots/), the same
// as host/tests/fixtures/gen_arm_fixtures.py builds them for the tests:
// - panda: panda.urdf with both finger joints locked at 0
//   (pinocchio::buildReducedModel), so the hand and fingers are rigidly part
//   of link 7; frame panda_hand_tcp;
// - fr3: fr3.urdf with the Franka Hand appended to joint 7 at link8 (hand
//   0.73 kg and two 0.015 kg fingers, turned -45 deg about the flange's z);
//   frame "tcp", 0.1034 m out.
// Both equal mocas's default model of that arm (to the flange, with the
// Franka Hand as end effector).
//
// Usage: arm_bench panda|fr3 URDF CONFIGS [REPETITIONS [ALGO]]
// (ALGO: crba, rnea or jacobian times that one alone.)
// Output, one line per figure: `pinocchio ALGO SET median_ns min_ns max_ns`
// (ns per call over REPETITIONS timed batches). Built and run by run.sh.
#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/model.hpp>
#include <pinocchio/algorithm/rnea.hpp>
#include <pinocchio/parsers/urdf.hpp>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

namespace pin = pinocchio;

struct State {
  Eigen::VectorXd q, v, a;
};

static std::vector<State> read_states(const char* path) {
  std::ifstream in(path);
  if (!in) {
    std::fprintf(stderr, "cannot open %s\n", path);
    std::exit(2);
  }
  std::vector<State> out;
  std::string line;
  int lineno = 0;
  while (std::getline(in, line)) {
    ++lineno;
    if (line.empty() || line[0] == '#') continue;
    std::istringstream s(line);
    double x[21];
    for (double& xi : x) {
      if (!(s >> xi)) {
        std::fprintf(stderr, "%s:%d: expected 21 numbers\n", path, lineno);
        std::exit(2);
      }
    }
    State st{Eigen::VectorXd(7), Eigen::VectorXd(7), Eigen::VectorXd(7)};
    for (int i = 0; i < 7; ++i) {
      st.q[i] = x[i];
      st.v[i] = x[7 + i];
      st.a[i] = x[14 + i];
    }
    out.push_back(st);
  }
  if (out.size() < 2) {
    std::fprintf(stderr, "%s: need the ready pose and at least one random state\n", path);
    std::exit(2);
  }
  return out;
}

template <class T>
static inline void keep(const T& x) {
  asm volatile("" : : "g"(&x) : "memory");
}

// Times `calls` calls of f(state) cycling over `states`, `reps` times;
// prints median, min and max ns per call.
template <class F>
static void time_it(const char* algo, const char* set, const std::vector<State>& states, int reps,
                    F f) {
  const int calls = 20000;
  for (int i = 0; i < calls / 4; ++i) f(states[i % states.size()]);  // warm-up
  std::vector<double> ns;
  for (int r = 0; r < reps; ++r) {
    auto t0 = std::chrono::steady_clock::now();
    size_t k = 0;
    for (int i = 0; i < calls; ++i) {
      f(states[k]);
      if (++k == states.size()) k = 0;
    }
    auto t1 = std::chrono::steady_clock::now();
    ns.push_back(std::chrono::duration<double, std::nano>(t1 - t0).count() / calls);
  }
  std::sort(ns.begin(), ns.end());
  std::printf("pinocchio %s %s %.1f %.1f %.1f\n", algo, set, ns[ns.size() / 2], ns.front(),
              ns.back());
}

static pin::Model panda(const char* urdf, std::string& tcp) {
  pin::Model full;
  pin::urdf::buildModel(urdf, full);
  std::vector<pin::JointIndex> locked{full.getJointId("panda_finger_joint1"),
                                      full.getJointId("panda_finger_joint2")};
  tcp = "panda_hand_tcp";
  return pin::buildReducedModel(full, locked, pin::neutral(full));
}

static pin::Model fr3(const char* urdf, std::string& tcp) {
  pin::Model model;
  pin::urdf::buildModel(urdf, model);
  const pin::JointIndex j7 = model.getJointId("joint7");
  const pin::SE3 flange = model.frames[model.getFrameId("link8")].placement;
  const pin::SE3 hand_frame =
      flange * pin::SE3(Eigen::AngleAxisd(-M_PI / 4, Eigen::Vector3d::UnitZ()).toRotationMatrix(),
                        Eigen::Vector3d::Zero());
  const pin::Inertia hand(0.73, Eigen::Vector3d(-0.01, 0.0, 0.03),
                          Eigen::Vector3d(0.001, 0.0025, 0.0017).asDiagonal());
  const pin::Inertia finger(0.015, Eigen::Vector3d::Zero(),
                            Eigen::Vector3d(2.375e-06, 2.375e-06, 7.5e-07).asDiagonal());
  model.appendBodyToJoint(j7, hand, hand_frame);
  const pin::SE3 at_fingers =
      hand_frame * pin::SE3(Eigen::Matrix3d::Identity(), Eigen::Vector3d(0.0, 0.0, 0.0584));
  model.appendBodyToJoint(j7, finger, at_fingers);
  model.appendBodyToJoint(j7, finger, at_fingers);
  const pin::SE3 tcp_pose =
      hand_frame * pin::SE3(Eigen::Matrix3d::Identity(), Eigen::Vector3d(0.0, 0.0, 0.1034));
  model.addFrame(pin::Frame("tcp", j7, 0, tcp_pose, pin::OP_FRAME));
  tcp = "tcp";
  return model;
}

int main(int argc, char** argv) {
  if (argc < 4 || argc > 6) {
    std::fprintf(stderr, "usage: %s panda|fr3 URDF CONFIGS [REPETITIONS [crba|rnea|jacobian]]\n",
                 argv[0]);
    return 2;
  }
  const std::string arm = argv[1];
  if (arm != "panda" && arm != "fr3") {
    std::fprintf(stderr, "the arm must be panda or fr3\n");
    return 2;
  }
  argv += 1;
  argc -= 1;
  const int reps = argc > 3 ? std::atoi(argv[3]) : 15;
  if (reps < 1) {
    std::fprintf(stderr, "REPETITIONS must be a positive integer\n");
    return 2;
  }
  const std::string only = argc > 4 ? argv[4] : "";
  if (!only.empty() && only != "crba" && only != "rnea" && only != "jacobian") {
    std::fprintf(stderr, "ALGO must be crba, rnea or jacobian\n");
    return 2;
  }
  auto wanted = [&](const char* algo) { return only.empty() || only == algo; };
  std::string tcp_name;
  pin::Model model = arm == "panda" ? panda(argv[1], tcp_name) : fr3(argv[1], tcp_name);
  if (model.nq != 7 || model.nv != 7 || !model.existFrame(tcp_name)) {
    std::fprintf(stderr, "unexpected model: nq %d nv %d\n", model.nq, model.nv);
    return 1;
  }
  pin::Data data(model);
  const pin::FrameIndex tcp = model.getFrameId(tcp_name);
  const std::vector<State> all = read_states(argv[2]);
  const std::vector<State> ready(all.begin(), all.begin() + 1);
  const std::vector<State> random(all.begin() + 1, all.end());

  // A sanity line on stderr: M[0][0] and g[1] at the ready pose.
  pin::crba(model, data, ready[0].q);
  const Eigen::VectorXd g = pin::computeGeneralizedGravity(model, data, ready[0].q);
  std::fprintf(stderr, "pinocchio %s, nq %d, M00 %.12f, g1 %.12f at ready\n", PINOCCHIO_VERSION,
               model.nq, data.M(0, 0), g[1]);

  Eigen::Matrix<double, 6, Eigen::Dynamic> J(6, model.nv);
  const std::vector<State>* sets[2] = {&ready, &random};
  const char* names[2] = {"ready", "random"};
  for (int s = 0; s < 2; ++s) {
    const auto& st = *sets[s];
    if (wanted("crba"))
      time_it("crba", names[s], st, reps, [&](const State& x) {
        pin::crba(model, data, x.q);
        keep(data.M);
      });
    if (wanted("rnea"))
      time_it("rnea", names[s], st, reps, [&](const State& x) {
        pin::rnea(model, data, x.q, x.v, x.a);
        keep(data.tau);
      });
    if (wanted("jacobian"))
      time_it("jacobian", names[s], st, reps, [&](const State& x) {
        J.setZero();
        pin::computeFrameJacobian(model, data, x.q, tcp, pin::LOCAL_WORLD_ALIGNED, J);
        keep(J);
      });
  }
  return 0;
}

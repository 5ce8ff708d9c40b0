// The other ranks' side of distributed.hpp: a loop over rank 0's messages.
#include <omp.h>

#include <chrono>
#include <cstdint>
#include <cstring>
#include <nlohmann/json.hpp>
#include <thread>

#include "dist/distributed.hpp"
#include "dist/messages.hpp"
#include "dist/transport.hpp"

namespace kessel::dist {

namespace {

using Clock = std::chrono::steady_clock;

// The tag of rank 0's next message. Polls with a growing pause (≤ 2 ms) instead of blocking in
// MPI, whose blocking calls spin a core that rank 0's threads may need while it works alone.
int await_message() {
  auto pause = std::chrono::microseconds(20);
  for (int tag = 0;;) {
    if (transport::probe(0, &tag)) return tag;
    std::this_thread::sleep_for(pause);
    pause = std::min(pause * 2, std::chrono::microseconds(2000));
  }
}

std::vector<double> as_doubles(const std::vector<char>& bytes) {
  std::vector<double> out(bytes.size() / sizeof(double));
  std::memcpy(out.data(), bytes.data(), out.size() * sizeof(double));
  return out;
}

class Server {
 public:
  Server(const LikelihoodFactory& make, const std::function<int()>& stop_signal)
      : make_(make), stop_signal_(stop_signal), results_(2) {}
  // Serves until rank 0 ends the job; returns its exit code.
  int run();

 private:
  const LikelihoodFactory& make_;
  const std::function<int()>& stop_signal_;
  LocalCopy copy_;
  std::unique_ptr<smc::WorkspacePool> workspaces_;  // the copy's, for its threads
  std::vector<double> result_[2];  // before their slots: destroyed after the requests
  transport::Slots results_;       // two result buffers, alternating, so a send overlaps the next chunk
  int next_result_ = 0;

  void setup(const std::vector<char>& description);
  void evaluate(const std::vector<char>& bytes);
};

void Server::setup(const std::vector<char>& description) {
  workspaces_.reset();
  copy_ = {};
  nlohmann::json reply = {{"ok", true}, {"node", transport::node_name()}, {"cores", omp_get_num_procs()},
                          {"node_cores", static_cast<int>(std::thread::hardware_concurrency())}};
  try {
    copy_ = make_(std::string(description.begin(), description.end()));
    workspaces_ = std::make_unique<smc::WorkspacePool>(copy_.threads);
    reply["threads"] = copy_.threads;
  } catch (const std::exception& e) {
    copy_ = {};
    reply = {{"ok", false}, {"error", e.what()}};
  }
  const std::string text = reply.dump();
  transport::send(0, message::kSetupReply, text.data(), text.size());
}

// One chunk: its columns through the copy's own evaluate_batch() (its OpenMP threads).
void Server::evaluate(const std::vector<char>& bytes) {
  const std::vector<double> in = as_doubles(bytes);
  constexpr auto H = message::header_doubles<message::BatchHeader>();
  if (in.size() < H || copy_.likelihood == nullptr)
    transport::abort_job("rank " + std::to_string(transport::rank()) + ": a batch before its problem", 1);
  const auto h = message::get_header<message::BatchHeader>(in.data());
  const auto d = static_cast<Eigen::Index>(h.d), cols = static_cast<Eigen::Index>(h.cols);
  const auto hr = static_cast<Eigen::Index>(h.handoff_rows), pr = static_cast<Eigen::Index>(h.payload_rows);
  const smc::LogLikelihood* target = h.kind == 0 ? copy_.likelihood.get() : copy_.likelihood->surrogate();
  if (target == nullptr || in.size() != H + static_cast<std::size_t>((d + hr) * cols))
    transport::abort_job("rank " + std::to_string(transport::rank()) + ": a malformed batch", 1);
  const Eigen::Map<const Eigen::MatrixXd> theta(in.data() + H, d, cols);
  Eigen::MatrixXd handoff = Eigen::Map<const Eigen::MatrixXd>(in.data() + H + d * cols, hr, cols);
  Eigen::MatrixXd payload = Eigen::MatrixXd::Zero(pr, cols);
  Eigen::VectorXd loglik(cols);
  smc::BatchContext ctx{static_cast<int>(h.stage), static_cast<int>(h.move), copy_.threads,
                        {pr > 0 ? &payload : nullptr, hr > 0 ? &handoff : nullptr}, workspaces_.get()};
  const auto t0 = Clock::now();
  target->evaluate_batch(theta, loglik, ctx);
  const double busy = std::chrono::duration<double>(Clock::now() - t0).count();
  const int slot = next_result_;
  next_result_ = 1 - next_result_;
  results_.wait(slot);  // the send of two chunks ago
  std::vector<double>& out = result_[slot];
  constexpr auto R = message::header_doubles<message::ResultHeader>();
  out.resize(R + static_cast<std::size_t>((1 + pr) * cols));
  message::put_header(out, message::ResultHeader{h.first, h.cols, h.payload_rows,
                                                 static_cast<double>(stop_signal_()), busy});
  Eigen::Map<Eigen::VectorXd>(out.data() + R, cols) = loglik;
  Eigen::Map<Eigen::MatrixXd>(out.data() + R + cols, pr, cols) = payload;
  results_.isend(slot, 0, message::kResult, out.data(), out.size() * sizeof(double));
}

int Server::run() {
  for (;;) {
    const int tag = await_message();
    const std::vector<char> bytes = transport::recv(0, tag);
    switch (tag) {
      case message::kSetup:
        setup(bytes);
        break;
      case message::kBatch:
        evaluate(bytes);
        break;
      case message::kTeardown:
        results_.wait(0), results_.wait(1);
        workspaces_.reset();  // before the likelihood that made them
        copy_ = {};
        break;
      case message::kEnd: {
        results_.wait(0), results_.wait(1);
        std::int32_t code = 1;
        if (bytes.size() == sizeof code) std::memcpy(&code, bytes.data(), sizeof code);
        return code;
      }
      default:
        transport::abort_job("rank " + std::to_string(transport::rank()) + ": an unknown message", 1);
    }
  }
}

}  // namespace

int serve(const LikelihoodFactory& make, const std::function<int()>& stop_signal) {
  try {
    return Server(make, stop_signal).run();
  } catch (const std::exception& e) {
    transport::abort_job("rank " + std::to_string(transport::rank()) + ": " + e.what(), 1);
  }
}

}  // namespace kessel::dist

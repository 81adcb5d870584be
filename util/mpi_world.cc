#include "util/mpi_world.h"

#include <mpi.h>

#include <algorithm>
#include <cstdlib>
#include <thread>

#include "util/error.h"

namespace vlaf {
namespace {

// The variables a launcher sets for its processes: Open MPI's mpirun, PMIx (srun --mpi=pmix)
// and PMI-1/2 (srun --mpi=pmi2, MPICH's hydra).
bool LaunchedByMpi() {
  for (const char* v : {"OMPI_COMM_WORLD_SIZE", "PMIX_RANK", "PMI_SIZE"}) {
    if (std::getenv(v) != nullptr) return true;
  }
  return false;
}

void Check(int rc, const char* call) {
  if (rc == MPI_SUCCESS) return;
  char text[MPI_MAX_ERROR_STRING];
  int len = 0;
  MPI_Error_string(rc, text, &len);
  Fail("MPI: {} failed: {}", call, std::string(text, static_cast<size_t>(len)));
}

}  // namespace

World::World() {
  if (!LaunchedByMpi()) return;
  int provided = 0;
  Check(MPI_Init_thread(nullptr, nullptr, MPI_THREAD_FUNNELED, &provided), "MPI_Init_thread");
  initialised_ = true;
  // Errors come back as return codes, turned into vlaf::Error, not as an abort inside MPI.
  MPI_Comm_set_errhandler(MPI_COMM_WORLD, MPI_ERRORS_RETURN);
  Check(MPI_Comm_rank(MPI_COMM_WORLD, &rank_), "MPI_Comm_rank");
  Check(MPI_Comm_size(MPI_COMM_WORLD, &size_), "MPI_Comm_size");
  MPI_Comm node;
  Check(MPI_Comm_split_type(MPI_COMM_WORLD, MPI_COMM_TYPE_SHARED, rank_, MPI_INFO_NULL, &node), "MPI_Comm_split_type");
  Check(MPI_Comm_size(node, &local_size_), "MPI_Comm_size");
  MPI_Comm_free(&node);
}

int World::ThreadsPerRank() const {
  const int cores = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  return std::max(1, cores / local_size_);
}

World::~World() {
  if (initialised_) MPI_Finalize();
}

World& World::Get() {
  static World world;
  return world;
}

void World::Barrier() {
  if (size_ > 1) Check(MPI_Barrier(MPI_COMM_WORLD), "MPI_Barrier");
}

std::string World::Broadcast(const std::string& value) {
  if (size_ == 1) return value;
  uint64_t n = value.size();
  Check(MPI_Bcast(&n, 1, MPI_UINT64_T, 0, MPI_COMM_WORLD), "MPI_Bcast");
  std::string out = is_root() ? value : std::string(n, '\0');
  if (n > 0) Check(MPI_Bcast(out.data(), static_cast<int>(n), MPI_BYTE, 0, MPI_COMM_WORLD), "MPI_Bcast");
  return out;
}

std::vector<std::string> World::AllGather(const std::string& value) {
  if (size_ == 1) return {value};
  if (value.size() > (1ull << 31) - 1)
    Fail("MPI: AllGather of {} bytes from rank {} is too large", value.size(), rank_);
  int n = static_cast<int>(value.size());
  std::vector<int> sizes(static_cast<size_t>(size_)), starts(static_cast<size_t>(size_));
  Check(MPI_Allgather(&n, 1, MPI_INT, sizes.data(), 1, MPI_INT, MPI_COMM_WORLD), "MPI_Allgather");
  uint64_t total = 0;
  for (int r = 0; r < size_; ++r) {
    starts[static_cast<size_t>(r)] = static_cast<int>(total);
    total += static_cast<uint64_t>(sizes[static_cast<size_t>(r)]);
  }
  if (total > (1ull << 31) - 1) Fail("MPI: AllGather of {} bytes in all is too large", total);
  std::string all(total, '\0');
  Check(MPI_Allgatherv(value.data(), n, MPI_BYTE, all.data(), sizes.data(), starts.data(), MPI_BYTE, MPI_COMM_WORLD),
        "MPI_Allgatherv");
  std::vector<std::string> out;
  for (int r = 0; r < size_; ++r) {
    out.push_back(all.substr(static_cast<size_t>(starts[static_cast<size_t>(r)]),
                             static_cast<size_t>(sizes[static_cast<size_t>(r)])));
  }
  return out;
}

void World::SumInPlace(double* values, size_t n) {
  if (size_ == 1 || n == 0) return;
  Check(MPI_Allreduce(MPI_IN_PLACE, values, static_cast<int>(n), MPI_DOUBLE, MPI_SUM, MPI_COMM_WORLD), "MPI_Allreduce");
}

void World::RunOnAllRanks(const std::string& what, const std::function<void()>& work) {
  if (size_ == 1) {
    work();
    return;
  }
  std::string error;
  try {
    work();
  } catch (const std::exception& e) {
    error = e.what();
    if (error.empty()) error = "failed";
  }
  const std::vector<std::string> all = AllGather(error);
  std::string message;
  for (int r = 0; r < size_; ++r) {
    if (all[static_cast<size_t>(r)].empty()) continue;
    message += fmt::format("{}rank {} of {}: {}", message.empty() ? "" : "; ", r, size_, all[static_cast<size_t>(r)]);
  }
  if (!message.empty()) Fail("{}: {}", what, message);
}

std::pair<size_t, size_t> BalancedRange(std::span<const uint64_t> weights, int part, int parts) {
  if (parts < 1 || part < 0 || part >= parts) Fail("BalancedRange: part {} of {}", part, parts);
  const size_t n = weights.size();
  long double total = 0;
  for (uint64_t w : weights) total += static_cast<long double>(w);
  const bool uniform = total == 0;
  if (uniform) total = static_cast<long double>(n);
  auto owner = [&](long double before, uint64_t w) {
    const long double mid = before + (uniform ? 0.5L : static_cast<long double>(w) / 2);
    return std::min(parts - 1, static_cast<int>(mid * parts / total));
  };
  size_t begin = n, end = n;
  long double before = 0;
  for (size_t i = 0; i < n; ++i) {
    const int o = owner(before, weights[i]);
    if (o == part && begin == n) begin = i;
    if (o > part) {
      end = i;
      break;
    }
    before += uniform ? 1 : static_cast<long double>(weights[i]);
  }
  if (begin == n) begin = end;  // no item is this part's: an empty run where it would be
  return {begin, end};
}

}  // namespace vlaf

// Runs produce(i) for i in [0, n) on up to `threads` worker threads and consume(i, result) on
// the calling thread in increasing i, so output is the same whatever the thread count. At most
// threads + 1 results are held at once, which bounds memory by a few items (shards, files).
// An exception from produce(i) is rethrown when item i's turn to be consumed comes; the items
// after it are abandoned.
#pragma once

#include <condition_variable>
#include <cstddef>
#include <exception>
#include <functional>
#include <map>
#include <mutex>
#include <optional>
#include <thread>
#include <vector>

namespace vlaf {

template <typename T>
void OrderedParallel(size_t n, int threads, const std::function<T(size_t)>& produce,
                     const std::function<void(size_t, T&&)>& consume) {
  if (threads <= 1) {
    for (size_t i = 0; i < n; ++i) consume(i, produce(i));
    return;
  }
  struct Slot {
    std::optional<T> value;
    std::exception_ptr error;
  };
  std::mutex mu;
  std::condition_variable cv;
  std::map<size_t, Slot> done;
  size_t next_to_start = 0, next_to_consume = 0;
  bool stop = false;
  const size_t window = static_cast<size_t>(threads) + 1;
  auto worker = [&] {
    while (true) {
      size_t i;
      {
        std::unique_lock<std::mutex> lock(mu);
        cv.wait(lock, [&] { return stop || next_to_start >= n || next_to_start < next_to_consume + window; });
        if (stop || next_to_start >= n) return;
        i = next_to_start++;
      }
      Slot slot;
      try {
        slot.value.emplace(produce(i));
      } catch (...) {
        slot.error = std::current_exception();
      }
      {
        std::lock_guard<std::mutex> lock(mu);
        done.emplace(i, std::move(slot));
      }
      cv.notify_all();
    }
  };
  std::vector<std::thread> pool;
  for (int t = 0; t < threads; ++t) pool.emplace_back(worker);
  auto finish = [&] {
    {
      std::lock_guard<std::mutex> lock(mu);
      stop = true;
    }
    cv.notify_all();
    for (auto& th : pool) th.join();
  };
  try {
    for (; next_to_consume < n;) {
      Slot slot;
      {
        std::unique_lock<std::mutex> lock(mu);
        cv.wait(lock, [&] { return done.count(next_to_consume) > 0; });
        slot = std::move(done.at(next_to_consume));
        done.erase(next_to_consume);
      }
      if (slot.error) std::rethrow_exception(slot.error);
      consume(next_to_consume, std::move(*slot.value));
      {
        std::lock_guard<std::mutex> lock(mu);
        ++next_to_consume;
      }
      cv.notify_all();
    }
  } catch (...) {
    finish();
    throw;
  }
  finish();
}

}  // namespace vlaf

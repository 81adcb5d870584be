#include "unlearn/audit_report.h"

#include <type_traits>
#include <vector>

namespace vlaf::unlearn {

namespace {

// Row r's metrics (its optional<double> members), in the Fields order.
std::vector<std::optional<double>*> Metrics(AuditRow& r) {
  std::vector<std::optional<double>*> out;
  Fields(r, [&](const char*, auto& m) {
    if constexpr (std::is_same_v<std::decay_t<decltype(m)>, std::optional<double>>) out.push_back(&m);
  });
  return out;
}

}  // namespace

AuditRow AuditRow::WithoutDrops() const {
  AuditRow r = *this;
  r.fad = r.fad_token = r.rad = r.rad_token = r.boundary_drop = r.boundary_drop_token = std::nullopt;
  return r;
}

AuditRow AuditRow::Minus(const AuditRow& reference) const {
  AuditRow a = *this, b = reference, d;
  const auto ours = Metrics(a), theirs = Metrics(b), out = Metrics(d);
  for (size_t i = 0; i < out.size(); ++i) {
    if (*ours[i] && *theirs[i]) *out[i] = **ours[i] - **theirs[i];
  }
  for (const auto& [slice, v] : svr_slices) {
    auto it = reference.svr_slices.find(slice);
    if (v && it != reference.svr_slices.end() && it->second) d.svr_slices[slice] = *v - *it->second;
  }
  return d;
}

}  // namespace vlaf::unlearn

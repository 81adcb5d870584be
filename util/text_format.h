// Text for people: HTML escaping for the report pages, and the one way a metric is printed.
#pragma once

#include <optional>
#include <string>

namespace vlaf {

// `text` with <, >, & and " replaced by their HTML entities.
std::string HtmlEscape(const std::string& text);

// A metric with three decimals, or "-" when it has no value.
std::string FormatMetric(const std::optional<double>& value);

}  // namespace vlaf

#pragma once
// Configuration-time validation: every rule throws InvalidArgument naming the field and value.

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>
#include <string_view>

#include <Eigen/Core>
#include <fmt/format.h>

namespace sightline {

/// Thrown at configuration time when a parameter is out of its domain. The message
/// names the offending field and its value, e.g. "QuadrotorParams.tau_roll = -0.1: must be > 0".
class InvalidArgument : public std::invalid_argument {
 public:
  InvalidArgument(std::string_view field, std::string_view value, std::string_view rule)
      : std::invalid_argument(fmt::format("{} = {}: {}", field, value, rule)), field_(field) {}
  /// The dotted name of the offending field.
  [[nodiscard]] const std::string& field() const noexcept { return field_; }

 private:
  std::string field_;
};

namespace check {

inline void finite(std::string_view field, double v) {
  if (!std::isfinite(v)) throw InvalidArgument(field, fmt::format("{}", v), "must be finite");
}
inline void positive(std::string_view field, double v) {
  finite(field, v);
  if (!(v > 0.0)) throw InvalidArgument(field, fmt::format("{}", v), "must be > 0");
}
inline void non_negative(std::string_view field, double v) {
  finite(field, v);
  if (!(v >= 0.0)) throw InvalidArgument(field, fmt::format("{}", v), "must be >= 0");
}
inline void in_range(std::string_view field, double v, double lo, double hi) {
  finite(field, v);
  if (!(v >= lo && v <= hi))
    throw InvalidArgument(field, fmt::format("{}", v), fmt::format("must lie in [{}, {}]", lo, hi));
}
inline void at_most(std::string_view field, long v, long hi) {
  if (v > hi) throw InvalidArgument(field, fmt::format("{}", v), fmt::format("must be <= {}", hi));
}

/// Every entry finite; the message names the first bad entry as field[i].
template <class Derived>
void finite(std::string_view field, const Eigen::DenseBase<Derived>& m) {
  for (Eigen::Index i = 0; i < m.size(); ++i) {
    const double v = m.derived().reshaped()(i);
    if (!std::isfinite(v))
      throw InvalidArgument(fmt::format("{}[{}]", field, i), fmt::format("{}", v), "must be finite");
  }
}
template <class Derived>
void non_negative(std::string_view field, const Eigen::DenseBase<Derived>& m) {
  finite(field, m);
  for (Eigen::Index i = 0; i < m.size(); ++i) {
    const double v = m.derived().reshaped()(i);
    if (!(v >= 0.0))
      throw InvalidArgument(fmt::format("{}[{}]", field, i), fmt::format("{}", v), "must be >= 0");
  }
}
template <class Derived>
void positive(std::string_view field, const Eigen::DenseBase<Derived>& m) {
  finite(field, m);
  for (Eigen::Index i = 0; i < m.size(); ++i) {
    const double v = m.derived().reshaped()(i);
    if (!(v > 0.0))
      throw InvalidArgument(fmt::format("{}[{}]", field, i), fmt::format("{}", v), "must be > 0");
  }
}

}  // namespace check
}  // namespace sightline

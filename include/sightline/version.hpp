#pragma once

#include <string_view>

namespace sightline {

/// The library's version as "major.minor.patch" (from the compiled library, so a
/// consumer sees the version it links against, not the one its headers claim).
[[nodiscard]] std::string_view version() noexcept;

}  // namespace sightline

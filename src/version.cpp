#include "sightline/version.hpp"

#include "sightline/config.hpp"

#define SIGHTLINE_STR2(x) #x
#define SIGHTLINE_STR(x) SIGHTLINE_STR2(x)

namespace sightline {

std::string_view version() noexcept {
  return SIGHTLINE_STR(SIGHTLINE_VERSION_MAJOR) "." SIGHTLINE_STR(SIGHTLINE_VERSION_MINOR) "." SIGHTLINE_STR(
      SIGHTLINE_VERSION_PATCH);
}

}  // namespace sightline

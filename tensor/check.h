// Error reporting for priormdm: the two tiers of checks. Not a logging facility.
//
// PM_CHECK(cond, parts...) guards public entry points (ops that take user shapes, modules, loaders,
// the CLI) and throws pm::Error with a message built from its parts, saying expected versus got.
// PM_DCHECK(cond) guards internal invariants and compiles out when NDEBUG is defined (Release).
// Library code never calls exit(); only main() turns a pm::Error into a message and an exit code.
#pragma once

#include <sstream>
#include <stdexcept>
#include <string>

namespace pm {

class Error : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

namespace detail {
template <class... Parts>
std::string concat(const Parts&... parts) {
  std::ostringstream out;
  (out << ... << parts);
  return out.str();
}
[[noreturn]] void throw_dcheck(const char* cond, const char* file, int line);
}  // namespace detail

}  // namespace pm

#define PM_CHECK(cond, ...)                                         \
  do {                                                              \
    if (!(cond)) [[unlikely]]                                       \
      throw ::pm::Error(::pm::detail::concat(__VA_ARGS__));         \
  } while (0)

#ifdef NDEBUG
#define PM_DCHECK(cond) ((void)0)
#else
#define PM_DCHECK(cond)                                                               \
  do {                                                                                \
    if (!(cond)) [[unlikely]] ::pm::detail::throw_dcheck(#cond, __FILE__, __LINE__); \
  } while (0)
#endif

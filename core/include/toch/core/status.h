#pragma once

/// The outcome of a check on user input: ok, or an error with a message a user can act on.

#include <sstream>
#include <string>
#include <string_view>
#include <utility>

namespace toch {

class [[nodiscard]] Status {
 public:
  static Status Ok() { return Status(); }
  static Status Error(std::string message) { return Status(std::move(message)); }

  bool ok() const { return !error_; }
  const std::string& message() const { return message_; }

 private:
  Status() = default;
  explicit Status(std::string message) : error_(true), message_(std::move(message)) {}

  bool error_ = false;
  std::string message_;
};

/// The error for an option outside its domain: "<option> = <value>. Violated constraint: <rule>",
/// `option` the qualified name ("FitterOptions::smoothness_weight"), `value` printed as
/// `operator<<` prints it: a floating-point number in 6 significant digits without trailing
/// zeros (`0`, `1.5`, `-0.001`, `1e+06`, `nan`, `inf`), an integer in full, a string as it is.
template <typename T>
Status ViolatedConstraint(std::string_view option, const T& value, std::string_view rule) {
  std::ostringstream out;
  out << option << " = " << value << ". Violated constraint: " << rule;
  return Status::Error(out.str());
}

}  // namespace toch

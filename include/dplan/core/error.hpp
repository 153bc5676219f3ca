// Error types shared by every dplan module (the policy is written down in docs/errors.md).
//
//   throw dplan::DataError(path, "objects[3].heading[17]", "value is NaN");
//   ...
//   catch (const dplan::DataError& e) { std::cerr << e.what() << '\n'; return 2; }
//
// Error      misuse and broken contracts (bad arguments, invalid config combinations).
// DataError  bad data at a boundary: a file, a field in it, a value. Names the file and the field.
#pragma once

#include <stdexcept>
#include <string>

namespace dplan {

/// Broken contract or misuse of an API. The message says what was expected.
class Error : public std::runtime_error {
 public:
  explicit Error(const std::string& message) : std::runtime_error(message) {}
};

/// Bad outside data: names the file (or resource) and the field that is wrong.
class DataError : public Error {
 public:
  DataError(std::string file, std::string field, const std::string& message)
      : Error(format(file, field, message)),
        file_(std::move(file)),
        field_(std::move(field)),
        message_(message) {}

  const std::string& file() const { return file_; }
  const std::string& field() const { return field_; }
  /// The message without the file and field prefix.
  const std::string& message() const { return message_; }

 private:
  static std::string format(const std::string& file, const std::string& field,
                            const std::string& message) {
    std::string out = file.empty() ? std::string("<input>") : file;
    if (!field.empty()) out += ": field '" + field + "'";
    out += ": " + message;
    return out;
  }

  std::string file_;
  std::string field_;
  std::string message_;
};

/// A scenario store that cannot be opened or written (wrong schema version, corrupt blob, I/O).
class StoreError : public DataError {
 public:
  using DataError::DataError;
};

/// An invalid configuration value (file or command line).
class ConfigError : public DataError {
 public:
  using DataError::DataError;
};

}  // namespace dplan

// JSON access that names the file and the JSON path in every error (private to dplan_io).
//
//   JsonDoc doc = JsonDoc::parse_file(path);
//   JsonRef root = doc.root();
//   double x = root["objects"][3]["position"][0]["x"].number();   // "objects[3].position[0].x"
#pragma once

#include <filesystem>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>

#include "dplan/core/error.hpp"

namespace dplan::io {

class JsonRef {
 public:
  JsonRef(const nlohmann::json* value, std::string path, const std::string* file)
      : value_(value), path_(std::move(path)), file_(file) {}

  const nlohmann::json& raw() const { return *value_; }
  const std::string& path() const { return path_; }
  const std::string& file() const { return *file_; }

  [[noreturn]] void fail(const std::string& message) const {
    throw DataError(*file_, path_, message);
  }

  bool has(const char* key) const { return value_->is_object() && value_->contains(key); }
  /// Member access; a missing key or a non-object throws.
  JsonRef operator[](const char* key) const;
  JsonRef operator[](const std::string& key) const { return (*this)[key.c_str()]; }
  /// Array element access with bounds check.
  JsonRef operator[](std::size_t i) const;
  std::optional<JsonRef> find(const char* key) const;

  bool is_null() const { return value_->is_null(); }
  bool is_array() const { return value_->is_array(); }
  bool is_object() const { return value_->is_object(); }
  bool is_number() const { return value_->is_number(); }
  bool is_string() const { return value_->is_string(); }

  std::size_t size() const;  ///< array or object size; throws for scalars
  /// A finite number (NaN / inf / non-numbers throw).
  double number() const;
  std::int64_t integer() const;
  bool boolean() const;
  /// true / false, or a number (non-zero = true), as ScenarioNet's nuScenes files store it.
  bool truthy() const;
  std::string string() const;
  /// Ids stored as a string or an integer.
  std::string id_string() const;

  template <typename Fn>
  void for_each(Fn&& fn) const {
    if (!value_->is_array()) fail("expected an array");
    for (std::size_t i = 0; i < value_->size(); ++i) fn(i, (*this)[i]);
  }
  template <typename Fn>
  void for_each_member(Fn&& fn) const {
    if (!value_->is_object()) fail("expected an object");
    for (auto it = value_->begin(); it != value_->end(); ++it) {
      fn(it.key(), JsonRef(&it.value(), path_.empty() ? it.key() : path_ + "." + it.key(), file_));
    }
  }

 private:
  const nlohmann::json* value_;
  std::string path_;
  const std::string* file_;
};

class JsonDoc {
 public:
  /// Reads and parses a file; a missing, unreadable, truncated or malformed file throws
  /// dplan::DataError naming the file (and the byte offset of a syntax error).
  static JsonDoc parse_file(const std::filesystem::path& path);
  static JsonDoc parse_string(std::string text, std::string origin);

  JsonRef root() const { return {&json_, "", &file_}; }
  const std::string& file() const { return file_; }
  /// The raw bytes (kept for content hashes).
  const std::string& bytes() const { return bytes_; }

 private:
  std::string file_;
  std::string bytes_;
  nlohmann::json json_;
};

}  // namespace dplan::io

#include "io/json_reader.hpp"

#include <cmath>
#include <fstream>

namespace dplan::io {

JsonRef JsonRef::operator[](const char* key) const {
  if (!value_->is_object()) fail(std::string("expected an object with key '") + key + "'");
  auto it = value_->find(key);
  const std::string child = path_.empty() ? std::string(key) : path_ + "." + key;
  if (it == value_->end()) throw DataError(*file_, child, "missing key");
  return {&*it, child, file_};
}

JsonRef JsonRef::operator[](std::size_t i) const {
  if (!value_->is_array()) fail("expected an array");
  const std::string child = path_ + "[" + std::to_string(i) + "]";
  if (i >= value_->size()) throw DataError(*file_, child, "index out of range");
  return {&(*value_)[i], child, file_};
}

std::optional<JsonRef> JsonRef::find(const char* key) const {
  if (!value_->is_object()) return std::nullopt;
  auto it = value_->find(key);
  if (it == value_->end()) return std::nullopt;
  return JsonRef(&*it, path_.empty() ? std::string(key) : path_ + "." + key, file_);
}

std::size_t JsonRef::size() const {
  if (!value_->is_array() && !value_->is_object()) fail("expected an array or object");
  return value_->size();
}

double JsonRef::number() const {
  if (!value_->is_number()) {
    if (value_->is_null()) fail("expected a number, got null");
    fail(std::string("expected a number, got ") + value_->type_name());
  }
  const double v = value_->get<double>();
  if (!std::isfinite(v)) fail("value is not finite");
  return v;
}

std::int64_t JsonRef::integer() const {
  if (value_->is_number_integer()) return value_->get<std::int64_t>();
  const double v = number();
  if (v != std::floor(v) || std::abs(v) > 9.0e15) fail("expected an integer");
  return static_cast<std::int64_t>(v);
}

bool JsonRef::boolean() const {
  if (!value_->is_boolean()) fail(std::string("expected true/false, got ") + value_->type_name());
  return value_->get<bool>();
}

bool JsonRef::truthy() const {
  if (value_->is_boolean()) return value_->get<bool>();
  if (value_->is_number()) return number() != 0.0;
  fail(std::string("expected a boolean or a number, got ") + value_->type_name());
}

std::string JsonRef::string() const {
  if (!value_->is_string()) fail(std::string("expected a string, got ") + value_->type_name());
  return value_->get<std::string>();
}

std::string JsonRef::id_string() const {
  if (value_->is_string()) return value_->get<std::string>();
  if (value_->is_number_integer()) return std::to_string(value_->get<std::int64_t>());
  fail(std::string("expected an id (string or integer), got ") + value_->type_name());
}

JsonDoc JsonDoc::parse_file(const std::filesystem::path& path) {
  const std::string file = path.string();
  std::ifstream in(path, std::ios::binary | std::ios::ate);
  if (!in) throw DataError(file, "", "cannot open file for reading");
  const auto size = static_cast<std::size_t>(in.tellg());
  std::string text(size, '\0');
  in.seekg(0);
  if (!in.read(text.data(), static_cast<std::streamsize>(size)))
    throw DataError(file, "", "read error");
  return parse_string(std::move(text), file);
}

JsonDoc JsonDoc::parse_string(std::string text, std::string origin) {
  JsonDoc doc;
  doc.file_ = std::move(origin);
  doc.bytes_ = std::move(text);
  const std::string& bytes = doc.bytes_;
  if (bytes.find_first_not_of(" \t\r\n") == std::string::npos) {
    throw DataError(doc.file_, "", "file is empty");
  }
  try {
    doc.json_ = nlohmann::json::parse(doc.bytes_);
  } catch (const nlohmann::json::parse_error& e) {
    std::string msg = "malformed JSON at byte " + std::to_string(e.byte);
    if (e.byte >= bytes.size()) msg += " (the file looks truncated)";
    // nlohmann's message ends with the lexer's diagnosis; keep that part.
    const std::string what = e.what();
    const auto pos = what.find("syntax error");
    if (pos != std::string::npos) msg += ": " + what.substr(pos);
    throw DataError(doc.file_, "", msg);
  } catch (const nlohmann::json::exception& e) {
    // e.g. "number overflow parsing '1e999'": a value that no double can hold.
    const std::string what = e.what();
    const auto pos = what.find("] ");
    throw DataError(
        doc.file_, "",
        "invalid JSON value: " + (pos == std::string::npos ? what : what.substr(pos + 2)));
  }
  return doc;
}

}  // namespace dplan::io

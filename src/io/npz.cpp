// .npy / .npz reading and writing. The .npy header is parsed by hand (a Python dict literal with
// exactly the keys 'descr', 'fortran_order' and 'shape'); zip containers go through libzip, in
// memory, so reading and writing never touch a half-written file.
#include "dplan/io/npz.hpp"

#include <zip.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <limits>
#include <memory>
#include <string_view>

#include "dplan/core/atomic_file.hpp"
#include "dplan/core/error.hpp"

static_assert(__BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__,
              "dplan's .npy code stores little-endian bytes and assumes a little-endian host");

namespace dplan::io {

namespace {

constexpr char kMagic[] = "\x93NUMPY";
constexpr std::size_t kMagicLen = 6;
// Absurd header lengths are refused before anything is scanned (NumPy itself stops at 10 kB
// by default; 16 MiB leaves room for any real header).
constexpr std::size_t kMaxHeaderLen = std::size_t{16} << 20;
// One member of an .npz is read fully into memory; a declared or actual size beyond this is
// treated as corrupt (a zip bomb or a broken central directory).
constexpr std::uint64_t kMaxMemberBytes = std::uint64_t{4} << 30;
constexpr std::size_t kMaxDims = 32;

// ---- errors ------------------------------------------------------------------------------------

// Where a parse is: the file and (inside an .npz) the member, so that messages name both.
struct Where {
  const std::string& file;
  const std::string& member;

  [[noreturn]] void fail(const std::string& part, const std::string& message) const {
    std::string field = member;
    if (!part.empty()) field += (field.empty() ? "" : ":") + part;
    throw DataError(file, field, message);
  }
};

// ---- dtypes ------------------------------------------------------------------------------------

struct DtypeInfo {
  NpyDtype dtype;
  char kind;
  std::size_t size;
};

constexpr DtypeInfo kDtypes[] = {
    {NpyDtype::kFloat16, 'f', 2}, {NpyDtype::kFloat32, 'f', 4}, {NpyDtype::kFloat64, 'f', 8},
    {NpyDtype::kInt8, 'i', 1},    {NpyDtype::kInt16, 'i', 2},   {NpyDtype::kInt32, 'i', 4},
    {NpyDtype::kInt64, 'i', 8},   {NpyDtype::kUInt8, 'u', 1},   {NpyDtype::kBool, 'b', 1},
};

std::size_t checked_mul(std::size_t a, std::size_t b, bool& overflow) {
  if (a != 0 && b > std::numeric_limits<std::size_t>::max() / a) {
    overflow = true;
    return 0;
  }
  return a * b;
}

float half_to_float(std::uint16_t h) {
  const int sign = (h >> 15) & 1;
  const int exponent = (h >> 10) & 0x1f;
  const int mantissa = h & 0x3ff;
  float v = 0.0f;
  if (exponent == 0) {
    v = std::ldexp(static_cast<float>(mantissa), -24);
  } else if (exponent == 31) {
    v = mantissa == 0 ? std::numeric_limits<float>::infinity()
                      : std::numeric_limits<float>::quiet_NaN();
  } else {
    v = std::ldexp(static_cast<float>(mantissa | 0x400), exponent - 25);
  }
  return sign ? -v : v;
}

template <typename T>
T load(const std::uint8_t* p) {
  T v;
  std::memcpy(&v, p, sizeof(T));
  return v;
}

// Calls f(double) for every element of a numeric array, in order.
template <typename F>
void for_each_value(const NpyArray& a, F&& f) {
  const auto n = static_cast<std::size_t>(a.numel());
  const std::size_t item = npy_item_size(a.dtype);
  if (a.dtype == NpyDtype::kUnicode) throw Error("npy: a unicode array has no numeric values");
  if (a.data.size() != n * item) {
    throw Error("npy: array data holds " + std::to_string(a.data.size()) + " bytes, shape needs " +
                std::to_string(n * item));
  }
  const std::uint8_t* p = a.data.data();
  for (std::size_t i = 0; i < n; ++i, p += item) {
    switch (a.dtype) {
      case NpyDtype::kFloat16:
        f(static_cast<double>(half_to_float(load<std::uint16_t>(p))));
        break;
      case NpyDtype::kFloat32:
        f(static_cast<double>(load<float>(p)));
        break;
      case NpyDtype::kFloat64:
        f(load<double>(p));
        break;
      case NpyDtype::kInt8:
        f(static_cast<double>(load<std::int8_t>(p)));
        break;
      case NpyDtype::kInt16:
        f(static_cast<double>(load<std::int16_t>(p)));
        break;
      case NpyDtype::kInt32:
        f(static_cast<double>(load<std::int32_t>(p)));
        break;
      case NpyDtype::kInt64:
        f(static_cast<double>(load<std::int64_t>(p)));
        break;
      case NpyDtype::kUInt8:
        f(static_cast<double>(*p));
        break;
      case NpyDtype::kBool:
        f(*p != 0 ? 1.0 : 0.0);
        break;
      case NpyDtype::kUnicode:
        break;
    }
  }
}

// ---- UTF-8 <-> UTF-32 --------------------------------------------------------------------------

bool valid_code_point(std::uint32_t c) { return c <= 0x10FFFF && (c < 0xD800 || c > 0xDFFF); }

std::vector<std::uint32_t> utf8_to_utf32(const std::string& s) {
  std::vector<std::uint32_t> out;
  out.reserve(s.size());
  for (std::size_t i = 0; i < s.size();) {
    const auto b0 = static_cast<unsigned char>(s[i]);
    std::size_t len = 0;
    std::uint32_t c = 0;
    if (b0 < 0x80) {
      len = 1;
      c = b0;
    } else if ((b0 & 0xE0) == 0xC0) {
      len = 2;
      c = b0 & 0x1F;
    } else if ((b0 & 0xF0) == 0xE0) {
      len = 3;
      c = b0 & 0x0F;
    } else if ((b0 & 0xF8) == 0xF0) {
      len = 4;
      c = b0 & 0x07;
    } else {
      throw Error("npy: invalid UTF-8 in a string value");
    }
    if (i + len > s.size()) throw Error("npy: truncated UTF-8 in a string value");
    for (std::size_t k = 1; k < len; ++k) {
      const auto b = static_cast<unsigned char>(s[i + k]);
      if ((b & 0xC0) != 0x80) throw Error("npy: invalid UTF-8 in a string value");
      c = (c << 6) | (b & 0x3F);
    }
    const bool overlong =
        (len == 2 && c < 0x80) || (len == 3 && c < 0x800) || (len == 4 && c < 0x10000);
    if (overlong || !valid_code_point(c)) throw Error("npy: invalid UTF-8 in a string value");
    out.push_back(c);
    i += len;
  }
  return out;
}

void append_utf8(std::string& out, std::uint32_t c) {
  if (c < 0x80) {
    out += static_cast<char>(c);
  } else if (c < 0x800) {
    out += static_cast<char>(0xC0 | (c >> 6));
    out += static_cast<char>(0x80 | (c & 0x3F));
  } else if (c < 0x10000) {
    out += static_cast<char>(0xE0 | (c >> 12));
    out += static_cast<char>(0x80 | ((c >> 6) & 0x3F));
    out += static_cast<char>(0x80 | (c & 0x3F));
  } else {
    out += static_cast<char>(0xF0 | (c >> 18));
    out += static_cast<char>(0x80 | ((c >> 12) & 0x3F));
    out += static_cast<char>(0x80 | ((c >> 6) & 0x3F));
    out += static_cast<char>(0x80 | (c & 0x3F));
  }
}

// ---- the header dict ---------------------------------------------------------------------------

struct Header {
  std::string descr;
  bool fortran_order = false;
  std::vector<std::int64_t> shape;
};

// A parser for the subset of Python literals NumPy writes: a dict of string keys to a string,
// True/False, or a tuple of integers.
class HeaderParser {
 public:
  HeaderParser(std::string_view text, const Where& where) : s_(text), where_(where) {}

  Header parse() {
    Header h;
    bool have_descr = false, have_fortran = false, have_shape = false;
    skip_ws();
    expect('{');
    skip_ws();
    while (!at('}')) {
      const std::string key = parse_string();
      skip_ws();
      expect(':');
      skip_ws();
      if (key == "descr") {
        if (have_descr) fail("duplicate key 'descr'");
        if (at('[')) fail("structured dtypes (a list 'descr') are not supported");
        h.descr = parse_string();
        have_descr = true;
      } else if (key == "fortran_order") {
        if (have_fortran) fail("duplicate key 'fortran_order'");
        h.fortran_order = parse_bool();
        have_fortran = true;
      } else if (key == "shape") {
        if (have_shape) fail("duplicate key 'shape'");
        h.shape = parse_shape();
        have_shape = true;
      } else {
        fail("unexpected key '" + key + "'");
      }
      skip_ws();
      if (at(',')) {
        ++i_;
        skip_ws();
      } else if (!at('}')) {
        fail("expected ',' or '}'");
      }
    }
    expect('}');
    skip_ws();
    if (i_ != s_.size()) fail("trailing characters after the dict");
    if (!have_descr || !have_fortran || !have_shape) {
      fail("the header must have the keys 'descr', 'fortran_order' and 'shape'");
    }
    return h;
  }

 private:
  [[noreturn]] void fail(const std::string& message) const {
    where_.fail("header", message + " (at byte " + std::to_string(i_) + ")");
  }
  bool at(char c) const { return i_ < s_.size() && s_[i_] == c; }
  void expect(char c) {
    if (!at(c)) fail(std::string("expected '") + c + "'");
    ++i_;
  }
  void skip_ws() {
    while (i_ < s_.size() && (s_[i_] == ' ' || s_[i_] == '\t' || s_[i_] == '\n' || s_[i_] == '\r'))
      ++i_;
  }
  std::string parse_string() {
    if (!at('\'') && !at('"')) fail("expected a quoted string");
    const char q = s_[i_++];
    std::string out;
    while (i_ < s_.size() && s_[i_] != q) {
      if (s_[i_] == '\\') fail("escape sequences are not supported in header strings");
      out += s_[i_++];
      if (out.size() > 256) fail("header string too long");
    }
    expect(q);
    return out;
  }
  bool parse_bool() {
    if (s_.compare(i_, 4, "True") == 0) {
      i_ += 4;
      return true;
    }
    if (s_.compare(i_, 5, "False") == 0) {
      i_ += 5;
      return false;
    }
    fail("expected True or False");
  }
  std::vector<std::int64_t> parse_shape() {
    std::vector<std::int64_t> shape;
    expect('(');
    skip_ws();
    while (!at(')')) {
      if (i_ >= s_.size() || s_[i_] < '0' || s_[i_] > '9') fail("expected a non-negative integer");
      std::int64_t v = 0;
      while (i_ < s_.size() && s_[i_] >= '0' && s_[i_] <= '9') {
        const int d = s_[i_++] - '0';
        if (v > (std::numeric_limits<std::int64_t>::max() - d) / 10) fail("dimension too large");
        v = v * 10 + d;
      }
      if (at('L')) ++i_;  // Python 2 longs
      shape.push_back(v);
      if (shape.size() > kMaxDims) fail("more than " + std::to_string(kMaxDims) + " dimensions");
      skip_ws();
      if (at(',')) {
        ++i_;
        skip_ws();
      } else if (!at(')')) {
        fail("expected ',' or ')' in the shape");
      }
    }
    expect(')');
    return shape;
  }

  std::string_view s_;
  const Where& where_;
  std::size_t i_ = 0;
};

// Parses the descr into a dtype; sets `swap` for big-endian multi-byte data and `chars` for
// unicode.
NpyDtype parse_descr(const std::string& d, bool& swap, std::size_t& chars, const Where& where) {
  swap = false;
  chars = 0;
  if (d.size() < 2) where.fail("descr", "unsupported dtype '" + d + "'");
  const char order = d[0];
  if (order != '<' && order != '>' && order != '|' && order != '=') {
    where.fail("descr", "unsupported dtype '" + d + "' (no byte-order character)");
  }
  const char kind = d[1];
  const std::string digits = d.substr(2);
  if (kind == 'O') where.fail("descr", "object arrays (pickles) are refused");
  std::size_t n = 0;
  if (digits.empty() || digits.size() > 9 ||
      !std::all_of(digits.begin(), digits.end(), [](char c) { return c >= '0' && c <= '9'; })) {
    where.fail("descr", "unsupported dtype '" + d + "'");
  }
  n = static_cast<std::size_t>(std::stoul(digits));
  if (kind == 'U') {
    if (n == 0) where.fail("descr", "unsupported dtype '" + d + "' (zero-width string)");
    swap = order == '>';
    chars = n;
    return NpyDtype::kUnicode;
  }
  for (const auto& info : kDtypes) {
    if (info.kind == kind && info.size == n) {
      if (order == '|' && n > 1) {
        where.fail("descr", "dtype '" + d + "' needs a byte order ('<' or '>')");
      }
      swap = order == '>' && n > 1;
      return info.dtype;
    }
  }
  where.fail("descr", "unsupported dtype '" + d + "' (supported: f2 f4 f8 i1 i2 i4 i8 u1 b1 U<n>)");
}

void byte_swap(std::vector<std::uint8_t>& data, std::size_t unit) {
  for (std::size_t i = 0; i + unit <= data.size(); i += unit) {
    std::reverse(data.begin() + static_cast<std::ptrdiff_t>(i),
                 data.begin() + static_cast<std::ptrdiff_t>(i + unit));
  }
}

NpyArray parse_npy_at(const std::uint8_t* bytes, std::size_t size, const Where& where) {
  if (bytes == nullptr && size != 0) where.fail("", "null buffer");
  if (size < kMagicLen + 2 || std::memcmp(bytes, kMagic, kMagicLen) != 0) {
    where.fail("magic", "not a .npy file (missing the \\x93NUMPY magic)");
  }
  const int major = bytes[6];
  const int minor = bytes[7];
  std::size_t header_len = 0;
  std::size_t preamble = 0;
  if (major == 1) {
    if (size < 10) where.fail("header", "truncated before the header length");
    header_len = static_cast<std::size_t>(bytes[8]) | (static_cast<std::size_t>(bytes[9]) << 8);
    preamble = 10;
  } else if (major == 2 || major == 3) {
    if (size < 12) where.fail("header", "truncated before the header length");
    header_len = static_cast<std::size_t>(bytes[8]) | (static_cast<std::size_t>(bytes[9]) << 8) |
                 (static_cast<std::size_t>(bytes[10]) << 16) |
                 (static_cast<std::size_t>(bytes[11]) << 24);
    preamble = 12;
  } else {
    where.fail("version", "unsupported .npy format version " + std::to_string(major) + "." +
                              std::to_string(minor));
  }
  if (minor != 0) {
    where.fail("version", "unsupported .npy format version " + std::to_string(major) + "." +
                              std::to_string(minor));
  }
  if (header_len > kMaxHeaderLen) {
    where.fail("header", "header length " + std::to_string(header_len) + " is absurd");
  }
  if (header_len > size - preamble) {
    where.fail("header", "truncated: the header needs " + std::to_string(header_len) +
                             " bytes, the file has " + std::to_string(size - preamble));
  }
  const std::string_view text(reinterpret_cast<const char*>(bytes + preamble), header_len);
  const Header h = HeaderParser(text, where).parse();
  if (h.fortran_order) {
    where.fail("fortran_order",
               "Fortran-ordered arrays are not supported (save with np.ascontiguousarray)");
  }
  bool swap = false;
  std::size_t chars = 0;
  NpyArray out;
  out.dtype = parse_descr(h.descr, swap, chars, where);
  out.shape = h.shape;
  bool overflow = false;
  std::size_t numel = 1;
  for (const std::int64_t d : h.shape)
    numel = checked_mul(numel, static_cast<std::size_t>(d), overflow);
  std::size_t item = npy_item_size(out.dtype);
  if (out.dtype == NpyDtype::kUnicode) item = checked_mul(item, chars, overflow);
  const std::size_t need = checked_mul(numel, item, overflow);
  const std::size_t have = size - preamble - header_len;
  if (overflow) where.fail("shape", "the shape's byte size overflows");
  if (need != have) {
    where.fail("data", (need > have ? "truncated: " : "size mismatch: ") +
                           std::string("the shape needs ") + std::to_string(need) +
                           " bytes of data, found " + std::to_string(have));
  }
  const std::uint8_t* data = bytes + preamble + header_len;
  out.data.assign(data, data + need);
  if (swap) byte_swap(out.data, out.dtype == NpyDtype::kUnicode ? 4 : npy_item_size(out.dtype));
  return out;
}

std::string shape_repr(const std::vector<std::int64_t>& shape) {
  std::string s = "(";
  for (std::size_t i = 0; i < shape.size(); ++i) {
    if (i > 0) s += ", ";
    s += std::to_string(shape[i]);
  }
  if (shape.size() == 1) s += ",";
  return s + ")";
}

// Bytes per element, unicode width included; throws when the data does not fit the shape.
std::size_t element_bytes(const NpyArray& a) {
  const auto n = static_cast<std::size_t>(a.numel());
  if (a.dtype != NpyDtype::kUnicode) {
    const std::size_t item = npy_item_size(a.dtype);
    if (a.data.size() != n * item) {
      throw Error("npy: array data holds " + std::to_string(a.data.size()) +
                  " bytes, its shape needs " + std::to_string(n * item));
    }
    return item;
  }
  if (n == 0) return 4;
  if (a.data.size() % (4 * n) != 0 || a.data.empty()) {
    throw Error("npy: unicode data of " + std::to_string(a.data.size()) +
                " bytes does not fit its shape");
  }
  return a.data.size() / n;
}

// ---- zip ---------------------------------------------------------------------------------------

std::string zip_message(zip_error_t* err) {
  const char* s = zip_error_strerror(err);
  return s != nullptr ? s : "unknown libzip error";
}

struct ZipCloser {
  void operator()(zip_t* z) const {
    if (z != nullptr) zip_discard(z);
  }
};
struct ZipFileCloser {
  void operator()(zip_file_t* f) const {
    if (f != nullptr) zip_fclose(f);
  }
};

std::vector<std::uint8_t> read_all(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw DataError(path.string(), "", "cannot open the file");
  std::vector<std::uint8_t> bytes;
  in.seekg(0, std::ios::end);
  const std::streamoff end = in.tellg();
  if (end < 0) throw DataError(path.string(), "", "cannot read the file");
  in.seekg(0, std::ios::beg);
  bytes.resize(static_cast<std::size_t>(end));
  if (!bytes.empty() && !in.read(reinterpret_cast<char*>(bytes.data()), end)) {
    throw DataError(path.string(), "", "cannot read the file");
  }
  return bytes;
}

// An empty zip archive: just the end-of-central-directory record (libzip writes nothing at all
// for an archive without members; NumPy's np.savez() with no arrays writes this).
constexpr std::uint8_t kEmptyZip[22] = {'P', 'K', 5, 6};

}  // namespace

// ---- public API --------------------------------------------------------------------------------

const char* npy_descr(NpyDtype dtype) {
  switch (dtype) {
    case NpyDtype::kFloat16:
      return "<f2";
    case NpyDtype::kFloat32:
      return "<f4";
    case NpyDtype::kFloat64:
      return "<f8";
    case NpyDtype::kInt8:
      return "|i1";
    case NpyDtype::kInt16:
      return "<i2";
    case NpyDtype::kInt32:
      return "<i4";
    case NpyDtype::kInt64:
      return "<i8";
    case NpyDtype::kUInt8:
      return "|u1";
    case NpyDtype::kBool:
      return "|b1";
    case NpyDtype::kUnicode:
      return "<U";
  }
  return "?";
}

std::size_t npy_item_size(NpyDtype dtype) {
  switch (dtype) {
    case NpyDtype::kFloat16:
      return 2;
    case NpyDtype::kFloat32:
      return 4;
    case NpyDtype::kFloat64:
      return 8;
    case NpyDtype::kInt8:
      return 1;
    case NpyDtype::kInt16:
      return 2;
    case NpyDtype::kInt32:
      return 4;
    case NpyDtype::kInt64:
      return 8;
    case NpyDtype::kUInt8:
    case NpyDtype::kBool:
      return 1;
    case NpyDtype::kUnicode:
      return 4;
  }
  return 0;
}

std::int64_t NpyArray::numel() const {
  std::int64_t n = 1;
  for (const std::int64_t d : shape) {
    if (d < 0) throw Error("npy: negative dimension in a shape");
    if (d != 0 && n > std::numeric_limits<std::int64_t>::max() / d) {
      throw Error("npy: the shape's element count overflows");
    }
    n *= d;
  }
  return n;
}

std::vector<float> NpyArray::to_float32() const {
  const auto n = static_cast<std::size_t>(numel());
  std::vector<float> out;
  if (dtype == NpyDtype::kFloat32 && data.size() == n * 4) {
    out.resize(n);
    if (n > 0) std::memcpy(out.data(), data.data(), data.size());
    return out;
  }
  out.reserve(n);
  for_each_value(*this, [&](double v) { out.push_back(static_cast<float>(v)); });
  return out;
}

std::vector<double> NpyArray::to_float64() const {
  std::vector<double> out;
  out.reserve(static_cast<std::size_t>(numel()));
  for_each_value(*this, [&](double v) { out.push_back(v); });
  return out;
}

std::vector<std::int64_t> NpyArray::to_int64() const {
  std::vector<std::int64_t> out;
  out.reserve(static_cast<std::size_t>(numel()));
  if (dtype == NpyDtype::kInt64) {
    element_bytes(*this);
    out.resize(static_cast<std::size_t>(numel()));
    if (!data.empty()) std::memcpy(out.data(), data.data(), data.size());
    return out;
  }
  for_each_value(*this, [&](double v) {
    // 2^63 is exactly representable; anything at or beyond it (or NaN) has no int64 value.
    if (!(v >= -9.2233720368547758e18 && v < 9.2233720368547758e18)) {
      throw Error("npy: value out of the int64 range");
    }
    out.push_back(static_cast<std::int64_t>(v));
  });
  return out;
}

NpyArray NpyArray::from_float32(std::vector<std::int64_t> shape, const std::vector<float>& values) {
  NpyArray a;
  a.dtype = NpyDtype::kFloat32;
  a.shape = std::move(shape);
  if (static_cast<std::size_t>(a.numel()) != values.size()) {
    throw Error("NpyArray::from_float32: " + std::to_string(values.size()) + " values for shape " +
                shape_repr(a.shape));
  }
  a.data.resize(values.size() * 4);
  if (!values.empty()) std::memcpy(a.data.data(), values.data(), a.data.size());
  return a;
}

NpyArray NpyArray::from_float64(std::vector<std::int64_t> shape,
                                const std::vector<double>& values) {
  NpyArray a;
  a.dtype = NpyDtype::kFloat64;
  a.shape = std::move(shape);
  if (static_cast<std::size_t>(a.numel()) != values.size()) {
    throw Error("NpyArray::from_float64: " + std::to_string(values.size()) + " values for shape " +
                shape_repr(a.shape));
  }
  a.data.resize(values.size() * 8);
  if (!values.empty()) std::memcpy(a.data.data(), values.data(), a.data.size());
  return a;
}

NpyArray NpyArray::from_int64(std::vector<std::int64_t> shape,
                              const std::vector<std::int64_t>& values) {
  NpyArray a;
  a.dtype = NpyDtype::kInt64;
  a.shape = std::move(shape);
  if (static_cast<std::size_t>(a.numel()) != values.size()) {
    throw Error("NpyArray::from_int64: " + std::to_string(values.size()) + " values for shape " +
                shape_repr(a.shape));
  }
  a.data.resize(values.size() * 8);
  if (!values.empty()) std::memcpy(a.data.data(), values.data(), a.data.size());
  return a;
}

NpyArray NpyArray::from_bool(std::vector<std::int64_t> shape, const std::vector<bool>& values) {
  NpyArray a;
  a.dtype = NpyDtype::kBool;
  a.shape = std::move(shape);
  if (static_cast<std::size_t>(a.numel()) != values.size()) {
    throw Error("NpyArray::from_bool: " + std::to_string(values.size()) + " values for shape " +
                shape_repr(a.shape));
  }
  a.data.resize(values.size());
  for (std::size_t i = 0; i < values.size(); ++i) a.data[i] = values[i] ? 1 : 0;
  return a;
}

NpyArray NpyArray::from_string(const std::string& value) {
  const std::vector<std::uint32_t> cps = utf8_to_utf32(value);
  NpyArray a;
  a.dtype = NpyDtype::kUnicode;
  // NumPy gives the empty string the width 1 ('<U1'), holding one NUL.
  a.data.assign(std::max<std::size_t>(cps.size(), 1) * 4, 0);
  if (!cps.empty()) std::memcpy(a.data.data(), cps.data(), cps.size() * 4);
  return a;
}

std::string NpyArray::as_string() const {
  if (dtype != NpyDtype::kUnicode) {
    throw Error(std::string("npy: as_string() on a non-string array (dtype ") + npy_descr(dtype) +
                ")");
  }
  if (numel() < 1) throw Error("npy: as_string() on an empty array");
  const std::size_t width = element_bytes(*this) / 4;
  std::size_t len = width;
  while (len > 0 && load<std::uint32_t>(data.data() + 4 * (len - 1)) == 0) --len;
  std::string out;
  out.reserve(len);
  for (std::size_t i = 0; i < len; ++i) {
    const auto c = load<std::uint32_t>(data.data() + 4 * i);
    if (!valid_code_point(c)) throw Error("npy: invalid code point in a unicode array");
    append_utf8(out, c);
  }
  return out;
}

NpyArray parse_npy(const std::uint8_t* bytes, std::size_t size, const std::string& origin) {
  const std::string member;
  return parse_npy_at(bytes, size, Where{origin, member});
}

NpyArray read_npy(const std::filesystem::path& path) {
  const auto bytes = read_all(path);
  return parse_npy(bytes.data(), bytes.size(), path.string());
}

std::vector<std::uint8_t> serialize_npy(const NpyArray& array) {
  const std::size_t item = element_bytes(array);
  std::string descr = npy_descr(array.dtype);
  if (array.dtype == NpyDtype::kUnicode) descr += std::to_string(item / 4);
  std::string header = "{'descr': '" + descr +
                       "', 'fortran_order': False, 'shape': " + shape_repr(array.shape) + ", }";
  // Pad with spaces and end with '\n' so that the data starts at a multiple of 64 bytes.
  std::size_t preamble = kMagicLen + 2 + 2;  // version 1.0: a 2-byte header length
  if ((preamble + header.size() + 1 + 63) / 64 * 64 - preamble > 65535) {
    preamble = kMagicLen + 2 + 4;  // version 2.0: a 4-byte header length
  }
  const std::size_t total = (preamble + header.size() + 1 + 63) / 64 * 64;
  header.append(total - preamble - header.size() - 1, ' ');
  header += '\n';
  // Filled with memcpy at fixed offsets (GCC 12 warns falsely on small vector inserts).
  std::vector<std::uint8_t> out(total + array.data.size());
  std::memcpy(out.data(), kMagic, kMagicLen);
  const std::size_t hl = header.size();
  if (preamble == 10) {
    out[6] = 1;
    out[7] = 0;
    out[8] = static_cast<std::uint8_t>(hl & 0xff);
    out[9] = static_cast<std::uint8_t>(hl >> 8);
  } else {
    out[6] = 2;
    out[7] = 0;
    for (int k = 0; k < 4; ++k) out[8 + k] = static_cast<std::uint8_t>((hl >> (8 * k)) & 0xff);
  }
  std::memcpy(out.data() + preamble, header.data(), hl);
  if (!array.data.empty()) std::memcpy(out.data() + total, array.data.data(), array.data.size());
  return out;
}

NpzArchive parse_npz(const std::uint8_t* bytes, std::size_t size, const std::string& origin) {
  const std::string no_member;
  const Where file_where{origin, no_member};
  if (size == 0) file_where.fail("", "empty file, not a zip archive");
  zip_error_t err;
  zip_error_init(&err);
  zip_source_t* src = zip_source_buffer_create(bytes, size, 0, &err);
  if (src == nullptr) {
    const std::string m = zip_message(&err);
    zip_error_fini(&err);
    file_where.fail("", "cannot read the zip archive: " + m);
  }
  std::unique_ptr<zip_t, ZipCloser> za(zip_open_from_source(src, ZIP_RDONLY | ZIP_CHECKCONS, &err));
  if (!za) {
    zip_source_free(src);
    const std::string m = zip_message(&err);
    zip_error_fini(&err);
    file_where.fail("", "not a valid zip archive: " + m);
  }
  zip_error_fini(&err);
  NpzArchive out;
  const zip_int64_t n = zip_get_num_entries(za.get(), 0);
  if (n < 0) file_where.fail("", "cannot list the zip members");
  for (zip_int64_t i = 0; i < n; ++i) {
    zip_stat_t st;
    zip_stat_init(&st);
    if (zip_stat_index(za.get(), static_cast<zip_uint64_t>(i), 0, &st) != 0 ||
        (st.valid & ZIP_STAT_NAME) == 0 || st.name == nullptr) {
      file_where.fail("member " + std::to_string(i), "cannot read the zip entry");
    }
    const std::string name = st.name;
    if (!name.empty() && name.back() == '/') continue;  // a directory entry
    const Where where{origin, name};
    if (name.size() <= 4 || name.compare(name.size() - 4, 4, ".npy") != 0) {
      where.fail("", "zip member is not a .npy file");
    }
    const std::string key = name.substr(0, name.size() - 4);
    if (out.count(key) != 0) where.fail("", "duplicate member");
    if ((st.valid & ZIP_STAT_SIZE) != 0 && st.size > kMaxMemberBytes) {
      where.fail("", "member of " + std::to_string(st.size) + " bytes is larger than the limit");
    }
    std::unique_ptr<zip_file_t, ZipFileCloser> f(
        zip_fopen_index(za.get(), static_cast<zip_uint64_t>(i), 0));
    if (!f) where.fail("", "cannot open the member: " + zip_message(zip_get_error(za.get())));
    std::vector<std::uint8_t> buf;
    const std::uint64_t declared = (st.valid & ZIP_STAT_SIZE) != 0 ? st.size : 0;
    buf.reserve(static_cast<std::size_t>(std::min<std::uint64_t>(declared, 64u << 20)));
    std::uint8_t chunk[1 << 16];
    for (;;) {
      const zip_int64_t got = zip_fread(f.get(), chunk, sizeof chunk);
      if (got < 0) {
        where.fail("", "corrupt member (bad compressed data or CRC): " +
                           zip_message(zip_file_get_error(f.get())));
      }
      if (got == 0) break;
      buf.insert(buf.end(), chunk, chunk + got);
      if (buf.size() > kMaxMemberBytes) where.fail("", "member larger than the limit");
    }
    if ((st.valid & ZIP_STAT_SIZE) != 0 && buf.size() != declared) {
      where.fail("", "member holds " + std::to_string(buf.size()) + " bytes, the zip says " +
                         std::to_string(declared));
    }
    out.emplace(key, parse_npy_at(buf.data(), buf.size(), where));
  }
  return out;
}

NpzArchive read_npz(const std::filesystem::path& path) {
  const auto bytes = read_all(path);
  return parse_npz(bytes.data(), bytes.size(), path.string());
}

void write_npz(const NpzArchive& archive, const std::filesystem::path& path, bool compress) {
  // Serialise first: a bad array is a contract error and nothing is written.
  std::vector<std::vector<std::uint8_t>> members;
  members.reserve(archive.size());
  for (const auto& [name, array] : archive) {
    if (name.empty()) throw Error("write_npz: an array with an empty name");
    members.push_back(serialize_npy(array));
  }
  if (archive.empty()) {
    write_file_atomic(path, std::string_view(reinterpret_cast<const char*>(kEmptyZip), 22));
    return;
  }
  zip_error_t err;
  zip_error_init(&err);
  zip_source_t* mem = zip_source_buffer_create(nullptr, 0, 0, &err);
  if (mem == nullptr) {
    zip_error_fini(&err);
    throw DataError(path.string(), "", "libzip cannot create a buffer");
  }
  zip_source_keep(mem);
  zip_t* za = zip_open_from_source(mem, ZIP_TRUNCATE, &err);
  if (za == nullptr) {
    const std::string m = zip_message(&err);
    zip_error_fini(&err);
    zip_source_free(mem);
    throw DataError(path.string(), "", "libzip cannot open a buffer: " + m);
  }
  zip_error_fini(&err);
  auto fail = [&](const std::string& what) {
    const std::string m = zip_message(zip_get_error(za));
    zip_discard(za);
    zip_source_free(mem);
    throw DataError(path.string(), "", what + ": " + m);
  };
  std::size_t k = 0;
  for (const auto& entry : archive) {
    const auto& bytes = members[k++];
    zip_source_t* s = zip_source_buffer(za, bytes.data(), bytes.size(), 0);
    if (s == nullptr) fail("cannot add " + entry.first);
    const zip_int64_t idx =
        zip_file_add(za, (entry.first + ".npy").c_str(), s, ZIP_FL_ENC_UTF_8 | ZIP_FL_OVERWRITE);
    if (idx < 0) {
      zip_source_free(s);
      fail("cannot add " + entry.first);
    }
    const auto uidx = static_cast<zip_uint64_t>(idx);
    if (zip_set_file_compression(za, uidx, compress ? ZIP_CM_DEFLATE : ZIP_CM_STORE, 0) != 0) {
      fail("cannot set the compression of " + entry.first);
    }
    // A fixed time stamp keeps the output a function of the arrays alone.
    zip_file_set_mtime(za, uidx, 347155200, 0);
  }
  if (zip_close(za) != 0) fail("cannot build the zip archive");
  // The archive now lives in `mem`; copy it out and write it atomically.
  std::string bytes;
  if (zip_source_open(mem) != 0 || zip_source_seek(mem, 0, SEEK_END) != 0) {
    zip_source_free(mem);
    throw DataError(path.string(), "", "cannot read back the zip buffer");
  }
  const zip_int64_t size = zip_source_tell(mem);
  if (size < 0 || zip_source_seek(mem, 0, SEEK_SET) != 0) {
    zip_source_close(mem);
    zip_source_free(mem);
    throw DataError(path.string(), "", "cannot read back the zip buffer");
  }
  bytes.resize(static_cast<std::size_t>(size));
  if (size > 0 && zip_source_read(mem, bytes.data(), static_cast<zip_uint64_t>(size)) != size) {
    zip_source_close(mem);
    zip_source_free(mem);
    throw DataError(path.string(), "", "cannot read back the zip buffer");
  }
  zip_source_close(mem);
  zip_source_free(mem);
  write_file_atomic(path, bytes);
}

}  // namespace dplan::io

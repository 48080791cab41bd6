#include <algorithm>
#include <array>
#include <cctype>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <limits>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>
#include <string_view>
#include <system_error>
#include <unordered_map>
#include <utility>
#include <vector>

#include "gltf_mesh.h"
#include "toch/core/mesh.h"
#include "toch/core/status.h"

namespace toch {
namespace {

namespace fs = std::filesystem;

/// The largest vertex or face count a `Mesh` can index with `int`.
constexpr int64_t kMaxCount = std::numeric_limits<int>::max();

// ---------------------------------------------------------------------------------------------
// Errors and files.

[[noreturn]] void ThrowFileError(const fs::path& path, const std::string& reason) {
  throw MeshIoError(path.string() + ": " + reason);
}

[[noreturn]] void ThrowLineError(const fs::path& path, int64_t line, const std::string& reason) {
  throw MeshIoError(path.string() + ":" + std::to_string(line) + ": " + reason);
}

std::string Quoted(std::string_view text) { return "'" + std::string(text) + "'"; }

std::string ErrnoMessage() { return std::generic_category().message(errno); }

struct FileCloser {
  void operator()(std::FILE* file) const { std::fclose(file); }
};
using File = std::unique_ptr<std::FILE, FileCloser>;

/// The whole content of `path`, read at once.
std::string ReadFile(const fs::path& path) {
  std::error_code error;
  const std::uintmax_t size = fs::file_size(path, error);
  if (error) ThrowFileError(path, "cannot read: " + error.message());
  File file(std::fopen(path.string().c_str(), "rb"));
  if (!file) ThrowFileError(path, "cannot open: " + ErrnoMessage());
  std::string content(size, '\0');
  if (std::fread(content.data(), 1, content.size(), file.get()) != content.size()) {
    ThrowFileError(path, std::ferror(file.get()) ? "cannot read: " + ErrnoMessage()
                                                 : "cannot read: the file shrank while read");
  }
  return content;
}

/// Replaces `path` by `content`.
void WriteFile(const fs::path& path, std::string_view content) {
  File file(std::fopen(path.string().c_str(), "wb"));
  if (!file) ThrowFileError(path, "cannot open for writing: " + ErrnoMessage());
  if (std::fwrite(content.data(), 1, content.size(), file.get()) != content.size() ||
      std::fclose(file.release()) != 0) {
    ThrowFileError(path, "cannot write: " + ErrnoMessage());
  }
}

enum class MeshFormat { kObj, kPly, kStl, kGltf };

MeshFormat FormatOf(const fs::path& path) {
  std::string extension = path.extension().string();
  std::transform(extension.begin(), extension.end(), extension.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  if (extension == ".obj") return MeshFormat::kObj;
  if (extension == ".ply") return MeshFormat::kPly;
  if (extension == ".stl") return MeshFormat::kStl;
  if (extension == ".gltf" || extension == ".glb") return MeshFormat::kGltf;
  ThrowFileError(path, "unsupported mesh file extension " + Quoted(extension) +
                           " (expected .obj, .ply, .stl, .gltf or .glb)");
}

// ---------------------------------------------------------------------------------------------
// Text.

bool IsBlank(char c) { return c == ' ' || c == '\t' || c == '\r' || c == '\v' || c == '\f'; }

/// Walks a buffer line by line. Lines are numbered from 1 and exclude their '\n'.
class LineReader {
 public:
  explicit LineReader(std::string_view text) : text_(text) {}

  /// Sets `line` to the next line; false at the end of the text.
  bool Next(std::string_view& line) {
    if (pos_ >= text_.size()) return false;
    size_t end = text_.find('\n', pos_);
    if (end == std::string_view::npos) end = text_.size();
    line = text_.substr(pos_, end - pos_);
    pos_ = end + 1;
    ++line_number_;
    return true;
  }

  /// The number of the line that `Next` returned last.
  int64_t line_number() const { return line_number_; }
  /// The offset of the first byte after that line.
  size_t offset() const { return std::min(pos_, text_.size()); }

 private:
  std::string_view text_;
  size_t pos_ = 0;
  int64_t line_number_ = 0;
};

/// Splits one line into blank-separated tokens.
class Tokenizer {
 public:
  explicit Tokenizer(std::string_view line) : line_(line) {}

  /// The next token; empty at the end of the line.
  std::string_view Next() {
    while (pos_ < line_.size() && IsBlank(line_[pos_])) ++pos_;
    const size_t begin = pos_;
    while (pos_ < line_.size() && !IsBlank(line_[pos_])) ++pos_;
    return line_.substr(begin, pos_ - begin);
  }

 private:
  std::string_view line_;
  size_t pos_ = 0;
};

/// Drops one leading '+', which `std::from_chars` does not accept.
std::string_view WithoutPlus(std::string_view token) {
  if (token.size() > 1 && token[0] == '+' && token[1] != '-') token.remove_prefix(1);
  return token;
}

/// Parses all of `token` as a decimal integer.
std::optional<int64_t> ParseInt(std::string_view token) {
  token = WithoutPlus(token);
  int64_t value = 0;
  const auto [end, error] = std::from_chars(token.data(), token.data() + token.size(), value);
  if (error != std::errc() || end != token.data() + token.size()) return std::nullopt;
  return value;
}

/// `value` rounded to `Real`, or an infinity of its sign when it is beyond the range of `Real`.
template <typename Real, typename Wide>
Real Narrow(Wide value) {
  if (std::abs(value) > static_cast<Wide>(std::numeric_limits<Real>::max())) {
    const Real infinity = std::numeric_limits<Real>::infinity();
    return value > 0 ? infinity : -infinity;
  }
  return static_cast<Real>(value);
}

/// Parses all of `token` as a `float` or `double`, rounded once from the decimal text, so that
/// shortest round-trip output reads back bit for bit. Values beyond the range of `Real` become
/// infinite, values below it zero; `inf` and `nan` are accepted (callers check finiteness).
template <typename Real>
std::optional<Real> ParseReal(std::string_view token) {
  token = WithoutPlus(token);
  const char* const first = token.data();
  const char* const last = first + token.size();
  Real value = 0;
  std::from_chars_result result = std::from_chars(first, last, value);
  if (result.ec == std::errc::result_out_of_range) {
    long double wide = 0;
    result = std::from_chars(first, last, wide);
    value = Narrow<Real>(wide);
  }
  if (result.ec != std::errc() || result.ptr != last) return std::nullopt;
  return value;
}

// ---------------------------------------------------------------------------------------------
// OBJ.

Mesh MakeMesh(const std::vector<float>& positions, const std::vector<int>& triangles) {
  Mesh mesh;
  mesh.vertices = Eigen::Map<const Points3f>(positions.data(),
                                             static_cast<Eigen::Index>(positions.size() / 3), 3);
  mesh.faces =
      Eigen::Map<const Faces>(triangles.data(), static_cast<Eigen::Index>(triangles.size() / 3), 3);
  return mesh;
}

/// Appends the fan triangulation (p0, pi, pi+1) of a polygon.
void AppendFan(const std::vector<int>& polygon, std::vector<int>& triangles) {
  for (size_t i = 1; i + 1 < polygon.size(); ++i) {
    triangles.insert(triangles.end(), {polygon[0], polygon[i], polygon[i + 1]});
  }
}

Mesh ReadObj(const fs::path& path, std::string_view text) {
  std::vector<float> positions;
  std::vector<int> triangles;
  std::vector<int> polygon;
  LineReader lines(text);
  std::string_view line;
  while (lines.Next(line)) {
    const auto fail = [&](const std::string& reason) {
      ThrowLineError(path, lines.line_number(), reason);
    };
    Tokenizer tokens(line.substr(0, line.find('#')));
    const std::string_view keyword = tokens.Next();
    if (keyword == "v") {
      if (static_cast<int64_t>(positions.size() / 3) == kMaxCount) fail("too many vertices");
      for (int axis = 0; axis < 3; ++axis) {
        const std::string_view token = tokens.Next();
        if (token.empty()) {
          fail("vertex has " + std::to_string(axis) + " coordinates, expected 3");
        }
        const std::optional<float> value = ParseReal<float>(token);
        if (!value) fail("invalid vertex coordinate " + Quoted(token));
        if (!std::isfinite(*value)) {
          fail("vertex coordinate " + Quoted(token) + " is not a finite float");
        }
        positions.push_back(*value);
      }
    } else if (keyword == "f") {
      const int64_t num_vertices = static_cast<int64_t>(positions.size() / 3);
      polygon.clear();
      for (std::string_view token = tokens.Next(); !token.empty(); token = tokens.Next()) {
        const std::optional<int64_t> index = ParseInt(token.substr(0, token.find('/')));
        if (!index) fail("invalid face vertex " + Quoted(token));
        if (*index == 0) fail("vertex index 0 (OBJ indices start at 1)");
        const int64_t resolved = *index > 0 ? *index - 1 : num_vertices + *index;
        if (resolved < 0 || resolved >= num_vertices) {
          fail("vertex index " + std::to_string(*index) + " out of range (" +
               std::to_string(num_vertices) + " vertices defined so far)");
        }
        polygon.push_back(static_cast<int>(resolved));
      }
      if (polygon.size() < 3) {
        fail("face has " + std::to_string(polygon.size()) + " vertices, expected at least 3");
      }
      AppendFan(polygon, triangles);
    }
  }
  return MakeMesh(positions, triangles);
}

void WriteObj(const fs::path& path, const Mesh& mesh) {
  std::string out;
  out.reserve(static_cast<size_t>(mesh.num_vertices()) * 40 +
              static_cast<size_t>(mesh.num_faces()) * 24);
  std::array<char, 64> buffer;
  const auto append = [&](auto value) {
    const auto result = std::to_chars(buffer.data(), buffer.data() + buffer.size(), value);
    out.append(buffer.data(), result.ptr);
  };
  for (int i = 0; i < mesh.num_vertices(); ++i) {
    out += 'v';
    for (int axis = 0; axis < 3; ++axis) {
      out += ' ';
      append(mesh.vertices(i, axis));
    }
    out += '\n';
  }
  for (int f = 0; f < mesh.num_faces(); ++f) {
    out += 'f';
    for (int corner = 0; corner < 3; ++corner) {
      out += ' ';
      append(mesh.faces(f, corner) + 1);
    }
    out += '\n';
  }
  WriteFile(path, out);
}

// ---------------------------------------------------------------------------------------------
// PLY.

enum class PlyType { kInt8, kUint8, kInt16, kUint16, kInt32, kUint32, kFloat32, kFloat64 };

struct PlyTypeInfo {
  std::string_view name;
  std::string_view sized_name;
  int size;
  bool is_integer;
  /// The range of an integer type; unused for the floating-point types.
  double min;
  double max;
};

const PlyTypeInfo& InfoOf(PlyType type) {
  static const std::array<PlyTypeInfo, 8> kInfo = {{
      {"char", "int8", 1, true, -128.0, 127.0},
      {"uchar", "uint8", 1, true, 0.0, 255.0},
      {"short", "int16", 2, true, -32768.0, 32767.0},
      {"ushort", "uint16", 2, true, 0.0, 65535.0},
      {"int", "int32", 4, true, -2147483648.0, 2147483647.0},
      {"uint", "uint32", 4, true, 0.0, 4294967295.0},
      {"float", "float32", 4, false, 0.0, 0.0},
      {"double", "float64", 8, false, 0.0, 0.0},
  }};
  return kInfo[static_cast<size_t>(type)];
}

std::optional<PlyType> ParsePlyType(std::string_view name) {
  for (int i = 0; i <= static_cast<int>(PlyType::kFloat64); ++i) {
    const PlyType type = static_cast<PlyType>(i);
    if (name == InfoOf(type).name || name == InfoOf(type).sized_name) return type;
  }
  return std::nullopt;
}

struct PlyProperty {
  std::string name;
  /// The value type; for a list, the type of its items.
  PlyType type = PlyType::kFloat32;
  /// The type of the item count; set only for a list.
  std::optional<PlyType> count_type;
};

struct PlyElement {
  std::string name;
  int64_t count = 0;
  /// The header line that declares it.
  int64_t line = 0;
  std::vector<PlyProperty> properties;
};

enum class PlyFormat { kAscii, kBinaryLittleEndian, kBinaryBigEndian };

struct PlyHeader {
  PlyFormat format = PlyFormat::kAscii;
  std::vector<PlyElement> elements;
  /// Where the body starts: a byte offset and the number of the line after `end_header`.
  size_t body_offset = 0;
  int64_t body_line = 0;
};

/// The parts of a PLY file that make a mesh.
struct PlyLayout {
  const PlyElement* vertex = nullptr;
  std::array<int, 3> xyz = {-1, -1, -1};
  /// Absent when the file has no faces.
  const PlyElement* face = nullptr;
  int face_indices = -1;
};

PlyHeader ParsePlyHeader(const fs::path& path, std::string_view text) {
  LineReader lines(text);
  std::string_view line;
  if (!lines.Next(line) || Tokenizer(line).Next() != "ply") {
    ThrowLineError(path, 1, "not a PLY file (no 'ply' magic line)");
  }
  PlyHeader header;
  bool has_format = false;
  while (true) {
    if (!lines.Next(line)) {
      ThrowLineError(path, lines.line_number(), "end of file in the header (no 'end_header')");
    }
    const auto fail = [&](const std::string& reason) {
      ThrowLineError(path, lines.line_number(), reason);
    };
    Tokenizer tokens(line);
    const std::string_view keyword = tokens.Next();
    if (keyword == "format") {
      if (has_format) fail("a second 'format' line");
      const std::string_view name = tokens.Next();
      const std::string_view version = tokens.Next();
      if (name == "ascii") {
        header.format = PlyFormat::kAscii;
      } else if (name == "binary_little_endian") {
        header.format = PlyFormat::kBinaryLittleEndian;
      } else if (name == "binary_big_endian") {
        header.format = PlyFormat::kBinaryBigEndian;
      } else {
        fail("unsupported format " + Quoted(name) +
             " (expected ascii, binary_little_endian or binary_big_endian)");
      }
      if (version != "1.0") fail("unsupported PLY version " + Quoted(version) + " (expected 1.0)");
      has_format = true;
    } else if (keyword == "element") {
      const std::string_view name = tokens.Next();
      const std::optional<int64_t> count = ParseInt(tokens.Next());
      if (name.empty() || !count || *count < 0) fail("expected 'element <name> <count>'");
      header.elements.push_back({std::string(name), *count, lines.line_number(), {}});
    } else if (keyword == "property") {
      if (header.elements.empty()) fail("a property before any element");
      PlyProperty property;
      const std::string_view first = tokens.Next();
      if (first == "list") {
        const std::string_view count_name = tokens.Next();
        const std::string_view item_name = tokens.Next();
        property.count_type = ParsePlyType(count_name);
        const std::optional<PlyType> item_type = ParsePlyType(item_name);
        if (!property.count_type || !InfoOf(*property.count_type).is_integer) {
          fail("list count type " + Quoted(count_name) + " is not an integer type");
        }
        if (!item_type) fail("unknown property type " + Quoted(item_name));
        property.type = *item_type;
      } else {
        const std::optional<PlyType> type = ParsePlyType(first);
        if (!type) fail("unknown property type " + Quoted(first));
        property.type = *type;
      }
      property.name = std::string(tokens.Next());
      if (property.name.empty()) fail("a property without a name");
      header.elements.back().properties.push_back(std::move(property));
    } else if (keyword == "end_header") {
      if (!has_format) fail("the header has no 'format' line");
      break;
    } else if (keyword != "comment" && keyword != "obj_info" && !keyword.empty()) {
      fail("unknown header keyword " + Quoted(keyword));
    }
  }
  header.body_offset = lines.offset();
  header.body_line = lines.line_number() + 1;
  return header;
}

PlyLayout FindPlyLayout(const fs::path& path, const PlyHeader& header) {
  PlyLayout layout;
  for (const PlyElement& element : header.elements) {
    if (element.name == "vertex" && !layout.vertex) layout.vertex = &element;
    if (element.name == "face" && !layout.face) layout.face = &element;
  }
  if (!layout.vertex) {
    ThrowLineError(path, header.body_line - 1, "the header has no 'vertex' element");
  }
  if (layout.vertex->count > kMaxCount) {
    ThrowLineError(path, layout.vertex->line, "too many vertices");
  }
  const std::vector<PlyProperty>& vertex_properties = layout.vertex->properties;
  for (int axis = 0; axis < 3; ++axis) {
    const std::string_view name = std::array<std::string_view, 3>{"x", "y", "z"}[axis];
    for (size_t p = 0; p < vertex_properties.size(); ++p) {
      if (vertex_properties[p].name == name && !vertex_properties[p].count_type) {
        layout.xyz[axis] = static_cast<int>(p);
      }
    }
    if (layout.xyz[axis] < 0) {
      ThrowLineError(path, layout.vertex->line,
                     "element 'vertex' has no scalar property " + Quoted(name));
    }
  }
  if (layout.face) {
    const std::vector<PlyProperty>& face_properties = layout.face->properties;
    for (size_t p = 0; p < face_properties.size(); ++p) {
      const PlyProperty& property = face_properties[p];
      if ((property.name == "vertex_indices" || property.name == "vertex_index") &&
          property.count_type && InfoOf(property.type).is_integer) {
        layout.face_indices = static_cast<int>(p);
      }
    }
    if (layout.face_indices < 0) {
      ThrowLineError(path, layout.face->line,
                     "element 'face' has no integer list 'vertex_indices' or 'vertex_index'");
    }
  }
  return layout;
}

/// Which element instance a body value belongs to, for error messages.
struct PlyCursor {
  const PlyElement* element;
  int64_t index;

  std::string Describe() const {
    return "element " + Quoted(element->name) + " index " + std::to_string(index) + " of " +
           std::to_string(element->count);
  }
};

/// Reads the values of an ascii body, token by token.
class PlyAsciiSource {
 public:
  PlyAsciiSource(const fs::path& path, std::string_view body, int64_t first_line)
      : path_(path), body_(body), line_(first_line) {}

  double Read(PlyType type, const PlyCursor& at) {
    const std::string_view token = NextToken(at);
    const PlyTypeInfo& info = InfoOf(type);
    if (info.is_integer) {
      const std::optional<int64_t> value = ParseInt(token);
      if (!value) Fail(at, "invalid " + std::string(info.name) + " value " + Quoted(token));
      const double wide = static_cast<double>(*value);
      if (wide < info.min || wide > info.max) {
        Fail(at, "value " + Quoted(token) + " out of range for " + std::string(info.name));
      }
      return wide;
    }
    const std::optional<double> value = type == PlyType::kFloat32
                                            ? std::optional<double>(ParseReal<float>(token))
                                            : ParseReal<double>(token);
    if (!value) Fail(at, "invalid " + std::string(info.name) + " value " + Quoted(token));
    return *value;
  }

  /// Ascii elements have no fixed size, so none is skipped at once.
  bool SkipElement(const PlyElement&) { return false; }

  [[noreturn]] void Fail(const PlyCursor& at, const std::string& reason) const {
    ThrowLineError(path_, line_, at.Describe() + ": " + reason);
  }

 private:
  std::string_view NextToken(const PlyCursor& at) {
    while (pos_ < body_.size() && (IsBlank(body_[pos_]) || body_[pos_] == '\n')) {
      if (body_[pos_] == '\n') ++line_;
      ++pos_;
    }
    if (pos_ == body_.size()) Fail(at, "unexpected end of file");
    const size_t begin = pos_;
    while (pos_ < body_.size() && !IsBlank(body_[pos_]) && body_[pos_] != '\n') ++pos_;
    return body_.substr(begin, pos_ - begin);
  }

  const fs::path& path_;
  std::string_view body_;
  size_t pos_ = 0;
  int64_t line_;
};

/// Reads the values of a binary body in either byte order.
class PlyBinarySource {
 public:
  PlyBinarySource(const fs::path& path, std::string_view body, bool big_endian)
      : path_(path), body_(body), big_endian_(big_endian) {}

  double Read(PlyType type, const PlyCursor& at) {
    const size_t size = static_cast<size_t>(InfoOf(type).size);
    if (body_.size() - pos_ < size) Fail(at, "unexpected end of binary data");
    uint64_t bits = 0;
    for (size_t i = 0; i < size; ++i) {
      const size_t byte = big_endian_ ? i : size - 1 - i;
      bits = (bits << 8) | static_cast<unsigned char>(body_[pos_ + byte]);
    }
    pos_ += size;
    return Decode(type, bits);
  }

  /// Skips all of an element whose properties are scalars at once; false if it has a list.
  bool SkipElement(const PlyElement& element) {
    size_t row_size = 0;
    for (const PlyProperty& property : element.properties) {
      if (property.count_type) return false;
      row_size += static_cast<size_t>(InfoOf(property.type).size);
    }
    if (row_size == 0) return true;
    const size_t rows_left = (body_.size() - pos_) / row_size;
    if (static_cast<uint64_t>(element.count) > rows_left) {
      Fail({&element, static_cast<int64_t>(rows_left)}, "unexpected end of binary data");
    }
    pos_ += static_cast<size_t>(element.count) * row_size;
    return true;
  }

  [[noreturn]] void Fail(const PlyCursor& at, const std::string& reason) const {
    ThrowFileError(path_, at.Describe() + ": " + reason);
  }

 private:
  static double Decode(PlyType type, uint64_t bits) {
    switch (type) {
      case PlyType::kInt8:
        return static_cast<int8_t>(static_cast<uint8_t>(bits));
      case PlyType::kUint8:
        return static_cast<uint8_t>(bits);
      case PlyType::kInt16:
        return static_cast<int16_t>(static_cast<uint16_t>(bits));
      case PlyType::kUint16:
        return static_cast<uint16_t>(bits);
      case PlyType::kInt32:
        return static_cast<int32_t>(static_cast<uint32_t>(bits));
      case PlyType::kUint32:
        return static_cast<uint32_t>(bits);
      case PlyType::kFloat32: {
        const uint32_t narrow = static_cast<uint32_t>(bits);
        float value;
        std::memcpy(&value, &narrow, sizeof(value));
        return value;
      }
      case PlyType::kFloat64: {
        double value;
        std::memcpy(&value, &bits, sizeof(value));
        return value;
      }
    }
    return 0.0;
  }

  const fs::path& path_;
  std::string_view body_;
  size_t pos_ = 0;
  bool big_endian_;
};

/// Reads every element of the body, keeping the vertex positions and the face triangles.
template <typename Source>
Mesh ReadPlyBody(const PlyHeader& header, const PlyLayout& layout, size_t body_size,
                 Source& source) {
  const int64_t num_vertices = layout.vertex->count;
  std::vector<float> positions;
  std::vector<int> triangles;
  std::vector<int> polygon;
  // Each vertex and face takes at least one byte, so a bogus count cannot reserve much.
  positions.reserve(3 * static_cast<size_t>(std::min<uint64_t>(num_vertices, body_size)));
  if (layout.face) {
    triangles.reserve(3 * static_cast<size_t>(std::min<uint64_t>(layout.face->count, body_size)));
  }
  for (const PlyElement& element : header.elements) {
    const bool is_vertex = &element == layout.vertex;
    const bool is_face = &element == layout.face;
    if (element.properties.empty()) continue;
    if (!is_vertex && !is_face && source.SkipElement(element)) continue;
    for (int64_t i = 0; i < element.count; ++i) {
      const PlyCursor at{&element, i};
      std::array<double, 3> xyz = {};
      for (int p = 0; p < static_cast<int>(element.properties.size()); ++p) {
        const PlyProperty& property = element.properties[p];
        if (!property.count_type) {
          const double value = source.Read(property.type, at);
          for (int axis = 0; axis < 3; ++axis) {
            if (is_vertex && p == layout.xyz[axis]) xyz[axis] = value;
          }
          continue;
        }
        const int64_t count = static_cast<int64_t>(source.Read(*property.count_type, at));
        if (count < 0) source.Fail(at, "negative list length " + std::to_string(count));
        const bool is_indices = is_face && p == layout.face_indices;
        polygon.clear();
        for (int64_t k = 0; k < count; ++k) {
          const double index = source.Read(property.type, at);
          if (!is_indices) continue;
          if (index < 0 || index >= static_cast<double>(num_vertices)) {
            source.Fail(at, "vertex index " + std::to_string(static_cast<int64_t>(index)) +
                                " out of range (" + std::to_string(num_vertices) + " vertices)");
          }
          polygon.push_back(static_cast<int>(index));
        }
        if (is_indices) {
          if (polygon.size() < 3) {
            source.Fail(at, "face has " + std::to_string(polygon.size()) +
                                " vertices, expected at least 3");
          }
          AppendFan(polygon, triangles);
        }
      }
      if (is_vertex) {
        for (const double value : xyz) {
          const float narrow = Narrow<float>(value);
          if (!std::isfinite(narrow)) source.Fail(at, "a vertex coordinate is not a finite float");
          positions.push_back(narrow);
        }
      }
    }
  }
  return MakeMesh(positions, triangles);
}

Mesh ReadPly(const fs::path& path, std::string_view text) {
  const PlyHeader header = ParsePlyHeader(path, text);
  const PlyLayout layout = FindPlyLayout(path, header);
  const std::string_view body = text.substr(header.body_offset);
  if (header.format == PlyFormat::kAscii) {
    PlyAsciiSource source(path, body, header.body_line);
    return ReadPlyBody(header, layout, body.size(), source);
  }
  PlyBinarySource source(path, body, header.format == PlyFormat::kBinaryBigEndian);
  return ReadPlyBody(header, layout, body.size(), source);
}

void AppendLittleEndian32(uint32_t bits, std::string& out) {
  for (int byte = 0; byte < 4; ++byte) out += static_cast<char>((bits >> (8 * byte)) & 0xFFu);
}

void WritePly(const fs::path& path, const Mesh& mesh) {
  std::string out = "ply\nformat binary_little_endian 1.0\n";
  out += "element vertex " + std::to_string(mesh.num_vertices()) + "\n";
  out += "property float x\nproperty float y\nproperty float z\n";
  out += "element face " + std::to_string(mesh.num_faces()) + "\n";
  out += "property list uchar int vertex_indices\nend_header\n";
  out.reserve(out.size() + static_cast<size_t>(mesh.num_vertices()) * 12 +
              static_cast<size_t>(mesh.num_faces()) * 13);
  for (int i = 0; i < mesh.num_vertices(); ++i) {
    for (int axis = 0; axis < 3; ++axis) {
      uint32_t bits;
      const float value = mesh.vertices(i, axis);
      std::memcpy(&bits, &value, sizeof(bits));
      AppendLittleEndian32(bits, out);
    }
  }
  for (int f = 0; f < mesh.num_faces(); ++f) {
    out += static_cast<char>(3);
    for (int corner = 0; corner < 3; ++corner) {
      AppendLittleEndian32(static_cast<uint32_t>(mesh.faces(f, corner)), out);
    }
  }
  WriteFile(path, out);
}

// ---------------------------------------------------------------------------------------------
// STL.

constexpr size_t kStlHeaderBytes = 80;
constexpr size_t kStlTriangleBytes = 50;

/// A binary STL is an 80-byte header, a `uint32` triangle count and 50 bytes per triangle; an
/// ASCII one may not have exactly that size. (Binary headers may begin with "solid" too.)
bool IsBinaryStl(std::string_view text) {
  if (text.size() < kStlHeaderBytes + 4) return false;
  uint32_t count = 0;
  for (int byte = 3; byte >= 0; --byte) {
    count = (count << 8) | static_cast<unsigned char>(text[kStlHeaderBytes + byte]);
  }
  return text.size() == kStlHeaderBytes + 4 + static_cast<uint64_t>(count) * kStlTriangleBytes;
}

/// Each triangle's three corners become three vertices; `ReadMesh`'s welding joins them.
Mesh ReadBinaryStl(const fs::path& path, std::string_view text) {
  const size_t count = (text.size() - kStlHeaderBytes - 4) / kStlTriangleBytes;
  if (3 * static_cast<uint64_t>(count) > static_cast<uint64_t>(kMaxCount)) {
    ThrowFileError(path, "too many triangles");
  }
  std::vector<float> positions;
  std::vector<int> triangles;
  positions.reserve(9 * count);
  triangles.reserve(3 * count);
  for (size_t t = 0; t < count; ++t) {
    // 12 bytes of normal (ignored: the winding defines the outside), 3 x 12 bytes of corners.
    const char* corner = text.data() + kStlHeaderBytes + 4 + t * kStlTriangleBytes + 12;
    for (int k = 0; k < 9; ++k) {
      uint32_t bits = 0;
      for (int byte = 3; byte >= 0; --byte) {
        bits = (bits << 8) | static_cast<unsigned char>(corner[4 * k + byte]);
      }
      float value;
      std::memcpy(&value, &bits, sizeof(value));
      if (!std::isfinite(value)) {
        ThrowFileError(path, "triangle " + std::to_string(t) + ": a vertex coordinate is not a "
                                                                "finite float");
      }
      positions.push_back(value);
    }
    for (int k = 0; k < 3; ++k) triangles.push_back(static_cast<int>(3 * t) + k);
  }
  return MakeMesh(positions, triangles);
}

Mesh ReadAsciiStl(const fs::path& path, std::string_view text) {
  std::vector<float> positions;
  std::vector<int> triangles;
  LineReader lines(text);
  std::string_view line;
  int corners = -1;  // Corners of the open facet; -1 outside a facet.
  bool solid = false;
  while (lines.Next(line)) {
    const auto fail = [&](const std::string& reason) {
      ThrowLineError(path, lines.line_number(), reason);
    };
    Tokenizer tokens(line);
    const std::string_view keyword = tokens.Next();
    if (keyword.empty()) continue;
    if (!solid) {
      if (keyword != "solid") fail("not an STL file (no 'solid' line, and not binary STL)");
      solid = true;
    } else if (keyword == "facet") {
      if (corners >= 0) fail("'facet' inside a facet");
      corners = 0;
    } else if (keyword == "vertex") {
      if (corners < 0) fail("'vertex' outside a facet");
      if (++corners > 3) fail("a facet has more than 3 vertices");
      if (static_cast<int64_t>(positions.size() / 3) == kMaxCount) fail("too many vertices");
      for (int axis = 0; axis < 3; ++axis) {
        const std::string_view token = tokens.Next();
        const std::optional<float> value = ParseReal<float>(token);
        if (!value) fail("invalid vertex coordinate " + Quoted(token));
        if (!std::isfinite(*value)) {
          fail("vertex coordinate " + Quoted(token) + " is not a finite float");
        }
        positions.push_back(*value);
      }
    } else if (keyword == "endfacet") {
      if (corners != 3) {
        fail("a facet has " + std::to_string(std::max(corners, 0)) + " vertices, expected 3");
      }
      const int first = static_cast<int>(positions.size() / 3) - 3;
      triangles.insert(triangles.end(), {first, first + 1, first + 2});
      corners = -1;
    }
  }
  if (!solid) ThrowFileError(path, "empty file (not an STL file)");
  if (corners >= 0) ThrowLineError(path, lines.line_number(), "end of file inside a facet");
  return MakeMesh(positions, triangles);
}

Mesh ReadStl(const fs::path& path, std::string_view text) {
  return IsBinaryStl(text) ? ReadBinaryStl(path, text) : ReadAsciiStl(path, text);
}

// ---------------------------------------------------------------------------------------------
// Welding.

/// Throws `std::invalid_argument` unless every vertex is finite and every face index is in range.
void CheckMesh(const Mesh& mesh, const char* caller) {
  if (!mesh.vertices.allFinite()) {
    throw std::invalid_argument(std::string(caller) + ": the mesh has a non-finite vertex");
  }
  if (mesh.num_faces() > 0 &&
      (mesh.faces.minCoeff() < 0 || mesh.faces.maxCoeff() >= mesh.num_vertices())) {
    throw std::invalid_argument(std::string(caller) + ": a face index is outside [0, " +
                                std::to_string(mesh.num_vertices()) + ")");
  }
}

/// Mixes three 64-bit keys into one hash.
size_t HashTriple(uint64_t a, uint64_t b, uint64_t c) {
  uint64_t h = a * 0x9E3779B97F4A7C15ull;
  h = (h ^ (h >> 29) ^ b) * 0xBF58476D1CE4E5B9ull;
  h = (h ^ (h >> 32) ^ c) * 0x94D049BB133111EBull;
  return static_cast<size_t>(h ^ (h >> 31));
}

/// For each vertex, the first vertex with a bit-identical position (`-0` equals `+0`).
std::vector<int> ExactRepresentatives(const Points3f& vertices) {
  using Key = std::array<uint32_t, 3>;
  struct KeyHash {
    size_t operator()(const Key& key) const { return HashTriple(key[0], key[1], key[2]); }
  };
  std::unordered_map<Key, int, KeyHash> first;
  first.reserve(static_cast<size_t>(vertices.rows()));
  std::vector<int> representative(static_cast<size_t>(vertices.rows()));
  for (int i = 0; i < vertices.rows(); ++i) {
    Key key;
    for (int axis = 0; axis < 3; ++axis) {
      const float value = vertices(i, axis) + 0.0f;  // Maps -0 to +0.
      std::memcpy(&key[axis], &value, sizeof(value));
    }
    representative[i] = first.try_emplace(key, i).first->second;
  }
  return representative;
}

/// For each vertex, the first earlier representative whose coordinates all lie within
/// `tolerance` of its own, or itself when there is none. Representatives are filed in a grid of
/// cells `tolerance` wide, so that a match can only lie in one of the 27 cells around a vertex.
std::vector<int> GridRepresentatives(const Points3f& vertices, double tolerance) {
  using Cell = std::array<int64_t, 3>;
  struct CellHash {
    size_t operator()(const Cell& cell) const {
      return HashTriple(static_cast<uint64_t>(cell[0]), static_cast<uint64_t>(cell[1]),
                        static_cast<uint64_t>(cell[2]));
    }
  };
  // Clamping keeps huge quotients representable and only merges distant cells, which the exact
  // distance test then tells apart.
  constexpr double kMaxCell = 0x1p60;
  const auto cell_of = [&](int i) {
    Cell cell;
    for (int axis = 0; axis < 3; ++axis) {
      const double q = std::floor(static_cast<double>(vertices(i, axis)) / tolerance);
      cell[axis] = static_cast<int64_t>(std::clamp(q, -kMaxCell, kMaxCell));
    }
    return cell;
  };
  const auto within = [&](int a, int b) {
    for (int axis = 0; axis < 3; ++axis) {
      const double d = static_cast<double>(vertices(a, axis)) - vertices(b, axis);
      if (std::abs(d) > tolerance) return false;
    }
    return true;
  };
  // Each cell holds a singly linked list of its representatives: `head` and `next`.
  std::unordered_map<Cell, int, CellHash> head;
  std::vector<int> next(static_cast<size_t>(vertices.rows()), -1);
  std::vector<int> representative(static_cast<size_t>(vertices.rows()));
  for (int i = 0; i < vertices.rows(); ++i) {
    const Cell cell = cell_of(i);
    int match = i;
    for (int64_t dx = -1; dx <= 1; ++dx) {
      for (int64_t dy = -1; dy <= 1; ++dy) {
        for (int64_t dz = -1; dz <= 1; ++dz) {
          const auto found = head.find({cell[0] + dx, cell[1] + dy, cell[2] + dz});
          if (found == head.end()) continue;
          for (int j = found->second; j >= 0; j = next[j]) {
            if (j < match && within(i, j)) match = j;
          }
        }
      }
    }
    representative[i] = match;
    if (match == i) {
      const auto [slot, inserted] = head.try_emplace(cell, i);
      if (!inserted) {
        next[i] = slot->second;
        slot->second = i;
      }
    }
  }
  return representative;
}

bool IsDegenerate(const Points3f& vertices, int a, int b, int c) {
  if (a == b || b == c || c == a) return true;
  const Vec3d pa = vertices.row(a).cast<double>().transpose();
  const Vec3d pb = vertices.row(b).cast<double>().transpose();
  const Vec3d pc = vertices.row(c).cast<double>().transpose();
  return ((pb - pa).cross(pc - pa).array() == 0.0).all();
}

}  // namespace

Mesh ReadMesh(const std::filesystem::path& path, const MeshReadOptions& options) {
  if (!(options.weld_tolerance >= 0.0 && std::isfinite(options.weld_tolerance))) {
    throw std::invalid_argument(ViolatedConstraint("MeshReadOptions::weld_tolerance",
                                                   options.weld_tolerance,
                                                   "weld_tolerance >= 0 and finite.")
                                    .message());
  }
  const MeshFormat format = FormatOf(path);
  Mesh mesh;
  if (format == MeshFormat::kGltf) {
    mesh = internal::ReadGltf(path);
  } else {
    const std::string text = ReadFile(path);
    mesh = format == MeshFormat::kObj   ? ReadObj(path, text)
           : format == MeshFormat::kPly ? ReadPly(path, text)
                                        : ReadStl(path, text);
  }
  if (options.weld) WeldAndClean(mesh, options.weld_tolerance, options.drop_degenerate_faces);
  return mesh;
}

void WriteMesh(const std::filesystem::path& path, const Mesh& mesh) {
  const MeshFormat format = FormatOf(path);
  if (format != MeshFormat::kObj && format != MeshFormat::kPly) {
    ThrowFileError(path, "writing " + Quoted(path.extension().string()) +
                             " is not supported (write .obj or .ply)");
  }
  CheckMesh(mesh, "WriteMesh");
  if (format == MeshFormat::kObj) {
    WriteObj(path, mesh);
  } else {
    WritePly(path, mesh);
  }
}

void WeldAndClean(Mesh& mesh, double tolerance, bool drop_degenerate_faces) {
  if (!(tolerance >= 0.0 && std::isfinite(tolerance))) {
    throw std::invalid_argument(
        ViolatedConstraint("WeldAndClean: tolerance", tolerance, "tolerance >= 0 and finite.")
            .message());
  }
  CheckMesh(mesh, "WeldAndClean");
  const std::vector<int> representative = tolerance == 0.0
                                              ? ExactRepresentatives(mesh.vertices)
                                              : GridRepresentatives(mesh.vertices, tolerance);
  // A representative comes before the vertices it absorbs, so one pass renumbers them all.
  std::vector<int> new_index(representative.size());
  int num_kept = 0;
  for (size_t i = 0; i < representative.size(); ++i) {
    const size_t r = static_cast<size_t>(representative[i]);
    new_index[i] = r == i ? num_kept++ : new_index[r];
  }
  Points3f vertices(num_kept, 3);
  for (size_t i = 0; i < representative.size(); ++i) {
    if (static_cast<size_t>(representative[i]) == i) {
      vertices.row(new_index[i]) = mesh.vertices.row(static_cast<Eigen::Index>(i));
    }
  }
  Faces faces(mesh.num_faces(), 3);
  int num_faces = 0;
  for (int f = 0; f < mesh.num_faces(); ++f) {
    const int a = new_index[static_cast<size_t>(mesh.faces(f, 0))];
    const int b = new_index[static_cast<size_t>(mesh.faces(f, 1))];
    const int c = new_index[static_cast<size_t>(mesh.faces(f, 2))];
    if (drop_degenerate_faces && IsDegenerate(vertices, a, b, c)) continue;
    faces.row(num_faces++) << a, b, c;
  }
  faces.conservativeResize(num_faces, 3);
  mesh.vertices = std::move(vertices);
  mesh.faces = std::move(faces);
}

}  // namespace toch

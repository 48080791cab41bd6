#include "toch/replay/recording.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <limits>
#include <msgpack.hpp>
#include <utility>

#include "record_framing.h"
#include "toch/transports/codec.h"

namespace toch::replay {
namespace {

using internal::RecordBytes;

/// The first bytes of every recording.
constexpr char kMagic[8] = {'T', 'O', 'C', 'H', 'R', 'E', 'C', '\n'};
constexpr std::size_t kMagicSize = sizeof(kMagic);

/// Record kinds.
constexpr std::uint8_t kKindHeader = 'H';
constexpr std::uint8_t kKindClean = 'C';
constexpr std::uint8_t kKindNoisy = 'N';

/// Throws `RecordingError` unless the header can be written.
void CheckHeader(const RecordingHeader& header, const std::string& origin) {
  const auto fail = [&](const std::string& what) {
    throw RecordingError(origin + ": header: " + what);
  };
  if (header.version != kRecordingVersion) {
    fail("version = " + std::to_string(header.version) + ", this library writes " +
         std::to_string(kRecordingVersion));
  }
  if (!(std::isfinite(header.fps) && header.fps > 0.0)) fail("fps must be positive and finite");
  if (header.object_num_vertices < 0 || header.object_num_faces < 0) {
    fail("object vertex and face counts must be >= 0");
  }
  if (header.phase_starts.empty()) {
    if (!header.phase_names.empty()) fail("phase_names without phase_starts");
    return;
  }
  const std::size_t count =
      header.phase_names.empty() ? kBasePhases.size() : header.phase_names.size();
  if (header.phase_starts.size() != count) {
    fail("phase_starts has " + std::to_string(header.phase_starts.size()) + " entries for " +
         std::to_string(count) + " phases");
  }
  if (header.phase_starts[0] != 0) fail("phase_starts[0] must be 0");
  for (std::size_t p = 1; p < count; ++p) {
    if (header.phase_starts[p] < header.phase_starts[p - 1]) {
      fail("phase_starts must be non-decreasing");
    }
  }
  if (header.phase_names.empty()) return;
  // The base phases in order, with at most one regrasp between grasp and hold.
  std::vector<Phase> phases;
  for (const std::string& name : header.phase_names) {
    const std::optional<Phase> phase = PhaseFromName(name);
    if (!phase) fail("phase_names: unknown phase '" + name + "'");
    phases.push_back(*phase);
  }
  std::vector<Phase> base = phases;
  const auto regrasp = std::find(base.begin(), base.end(), Phase::kRegrasp);
  const bool placed = regrasp == base.end() ||
                      (regrasp != base.begin() && *(regrasp - 1) == Phase::kGrasp);
  if (regrasp != base.end()) base.erase(regrasp);
  if (!placed || !std::equal(base.begin(), base.end(), kBasePhases.begin(), kBasePhases.end())) {
    fail("phase_names must be approach, grasp, [regrasp,] hold, release, retreat");
  }
}

std::string EncodeHeader(const RecordingHeader& h) {
  msgpack::sbuffer buffer;
  msgpack::packer<msgpack::sbuffer> pk(buffer);
  pk.pack_map(h.phase_names.empty() ? 12 : 13);
  pk.pack(std::string("v"));
  pk.pack(h.version);
  pk.pack(std::string("fps"));
  pk.pack(h.fps);
  pk.pack(std::string("seed"));
  pk.pack(h.seed);
  pk.pack(std::string("split"));
  pk.pack(h.split);
  pk.pack(std::string("noise_set"));
  pk.pack(h.noise_set);
  pk.pack(std::string("object_id"));
  pk.pack(h.object_id);
  pk.pack(std::string("object_mesh"));
  pk.pack(h.object_mesh);
  pk.pack(std::string("object_nv"));
  pk.pack(h.object_num_vertices);
  pk.pack(std::string("object_nf"));
  pk.pack(h.object_num_faces);
  pk.pack(std::string("source"));
  pk.pack(h.source);
  pk.pack(std::string("grasp"));
  pk.pack(h.grasp);
  pk.pack(std::string("phase_starts"));
  pk.pack(h.phase_starts);
  if (!h.phase_names.empty()) {
    pk.pack(std::string("phase_names"));
    pk.pack(h.phase_names);
  }
  return std::string(buffer.data(), buffer.size());
}

/// Parses a header payload. Throws `RecordingError` prefixed with `where`.
RecordingHeader DecodeHeader(const std::string& payload, const std::string& where) {
  const auto fail = [&](const std::string& what) -> RecordingError {
    return RecordingError(where + ": " + what);
  };
  msgpack::object_handle handle;
  try {
    std::size_t offset = 0;
    const msgpack::unpack_limit limit(1024, 64, 1u << 16, 1u << 16, 1u << 16, 4);
    handle = msgpack::unpack(payload.data(), payload.size(), offset, nullptr, nullptr, limit);
    if (offset != payload.size()) throw fail("trailing bytes after the header map");
  } catch (const RecordingError&) {
    throw;
  } catch (const std::exception& e) {
    throw fail(std::string("the header is not valid msgpack (") + e.what() + ")");
  }
  const msgpack::object& root = handle.get();
  if (root.type != msgpack::type::MAP) throw fail("the header is not a msgpack map");

  RecordingHeader h;
  // The first 12 keys are required, `phase_names` is optional.
  constexpr int kRequiredKeys = 12;
  constexpr int kKeys = 13;
  std::array<bool, kKeys> seen{};
  const char* const keys[kKeys] = {"v",         "fps",       "seed",         "split",
                                   "noise_set", "object_id", "object_mesh",  "object_nv",
                                   "object_nf", "source",    "grasp",        "phase_starts",
                                   "phase_names"};
  for (std::uint32_t i = 0; i < root.via.map.size; ++i) {
    const msgpack::object& key = root.via.map.ptr[i].key;
    const msgpack::object& value = root.via.map.ptr[i].val;
    if (key.type != msgpack::type::STR) throw fail("a header key is not a string");
    const std::string name(key.via.str.ptr, key.via.str.size);
    int index = -1;
    for (int k = 0; k < kKeys; ++k) {
      if (name == keys[k]) index = k;
    }
    if (index < 0) continue;  // Keys of later versions are ignored.
    if (seen[index]) throw fail("header key '" + name + "' appears twice");
    seen[index] = true;
    try {
      switch (index) {
        case 0:
          h.version = value.as<int>();
          break;
        case 1:
          h.fps = value.as<double>();
          break;
        case 2:
          h.seed = value.as<std::uint64_t>();
          break;
        case 3:
          h.split = value.as<std::string>();
          break;
        case 4:
          h.noise_set = value.as<std::string>();
          break;
        case 5:
          h.object_id = value.as<std::string>();
          break;
        case 6:
          h.object_mesh = value.as<std::string>();
          break;
        case 7:
          h.object_num_vertices = value.as<std::int64_t>();
          break;
        case 8:
          h.object_num_faces = value.as<std::int64_t>();
          break;
        case 9:
          h.source = value.as<std::string>();
          break;
        case 10:
          h.grasp = value.as<std::string>();
          break;
        case 11:
          h.phase_starts = value.as<std::vector<std::int64_t>>();
          break;
        default:
          h.phase_names = value.as<std::vector<std::string>>();
          break;
      }
    } catch (const std::exception&) {
      throw fail("header key '" + name + "' has the wrong type");
    }
  }
  for (int k = 0; k < kRequiredKeys; ++k) {
    if (!seen[k]) throw fail(std::string("the header lacks key '") + keys[k] + "'");
  }
  if (h.version < 1 || h.version > kRecordingVersion) {
    throw fail("format version " + std::to_string(h.version) + " is not supported (this library " +
               "reads 1 to " + std::to_string(kRecordingVersion) + ")");
  }
  h.version = kRecordingVersion;
  CheckHeader(h, where);
  return h;
}

std::string EncodeFrame(const transports::FrameMsg& frame, const char* stream, std::int64_t index,
                        const std::string& origin) {
  if (const auto error = transports::Validate(frame)) {
    throw RecordingError(origin + ": " + stream + " frame " + std::to_string(index) + ": " +
                         error->message);
  }
  return transports::Encode(frame);
}

}  // namespace

const char* PhaseName(Phase phase) {
  switch (phase) {
    case Phase::kApproach:
      return "approach";
    case Phase::kGrasp:
      return "grasp";
    case Phase::kRegrasp:
      return "regrasp";
    case Phase::kHold:
      return "hold";
    case Phase::kRelease:
      return "release";
    case Phase::kRetreat:
      return "retreat";
  }
  return "unknown";
}

std::optional<Phase> PhaseFromName(std::string_view name) {
  for (Phase phase : {Phase::kApproach, Phase::kGrasp, Phase::kRegrasp, Phase::kHold,
                      Phase::kRelease, Phase::kRetreat}) {
    if (name == PhaseName(phase)) return phase;
  }
  return std::nullopt;
}

std::vector<Phase> PhasesOf(const RecordingHeader& header) {
  if (header.phase_starts.empty()) return {};
  if (header.phase_names.empty()) return {kBasePhases.begin(), kBasePhases.end()};
  std::vector<Phase> phases;
  for (const std::string& name : header.phase_names) phases.push_back(*PhaseFromName(name));
  return phases;
}

Phase PhaseOfFrame(const RecordingHeader& header, std::int64_t index) {
  const std::vector<Phase> phases = PhasesOf(header);
  if (phases.empty()) throw std::invalid_argument("PhaseOfFrame: the header has no phase_starts");
  std::size_t p = 0;
  while (p + 1 < phases.size() && index >= header.phase_starts[p + 1]) ++p;
  return phases[p];
}

std::vector<Phase> FramePhases(const RecordingHeader& header, std::int64_t num_frames) {
  std::vector<Phase> out;
  if (header.phase_starts.empty()) return out;
  const std::vector<Phase> phases = PhasesOf(header);
  out.reserve(static_cast<std::size_t>(std::max<std::int64_t>(0, num_frames)));
  std::size_t p = 0;
  for (std::int64_t i = 0; i < num_frames; ++i) {
    while (p + 1 < phases.size() && i >= header.phase_starts[p + 1]) ++p;
    out.push_back(phases[p]);
  }
  return out;
}

std::optional<std::int64_t> PhaseStart(const RecordingHeader& header, Phase phase) {
  const std::vector<Phase> phases = PhasesOf(header);
  const auto it = std::find(phases.begin(), phases.end(), phase);
  if (it == phases.end()) return std::nullopt;
  return header.phase_starts[static_cast<std::size_t>(it - phases.begin())];
}

RecordingWriter::RecordingWriter(const std::filesystem::path& path, const RecordingHeader& header)
    : path_(path) {
  CheckHeader(header, path.string());
  out_.open(path, std::ios::binary | std::ios::trunc);
  if (!out_) throw RecordingError(path.string() + ": cannot open for writing");
  out_.write(kMagic, kMagicSize);
  WriteRecord(kKindHeader, EncodeHeader(header));
}

void RecordingWriter::Append(const transports::FrameMsg& clean, const transports::FrameMsg& noisy) {
  WriteRecord(kKindClean, EncodeFrame(clean, "clean", num_frames_, path_.string()));
  WriteRecord(kKindNoisy, EncodeFrame(noisy, "noisy", num_frames_, path_.string()));
  ++num_frames_;
}

void RecordingWriter::Close() {
  if (!out_.is_open()) return;
  out_.close();
  if (!out_) throw RecordingError(path_.string() + ": write failed");
}

void RecordingWriter::WriteRecord(std::uint8_t kind, const std::string& payload) {
  const std::string bytes = RecordBytes(kind, payload);
  out_.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  if (!out_) throw RecordingError(path_.string() + ": write failed");
}

std::string EncodeRecording(const Recording& recording) {
  const std::string origin = "recording";
  if (recording.clean.size() != recording.noisy.size()) {
    throw RecordingError(origin + ": " + std::to_string(recording.clean.size()) +
                         " clean frames but " + std::to_string(recording.noisy.size()) +
                         " noisy frames");
  }
  CheckHeader(recording.header, origin);
  std::string out(kMagic, kMagicSize);
  out += RecordBytes(kKindHeader, EncodeHeader(recording.header));
  for (std::size_t i = 0; i < recording.clean.size(); ++i) {
    const auto index = static_cast<std::int64_t>(i);
    out += RecordBytes(kKindClean, EncodeFrame(recording.clean[i], "clean", index, origin));
    out += RecordBytes(kKindNoisy, EncodeFrame(recording.noisy[i], "noisy", index, origin));
  }
  return out;
}

void WriteRecording(const std::filesystem::path& path, const Recording& recording) {
  if (recording.clean.size() != recording.noisy.size()) {
    throw RecordingError(path.string() + ": " + std::to_string(recording.clean.size()) +
                         " clean frames but " + std::to_string(recording.noisy.size()) +
                         " noisy frames");
  }
  RecordingWriter writer(path, recording.header);
  for (std::size_t i = 0; i < recording.clean.size(); ++i) {
    writer.Append(recording.clean[i], recording.noisy[i]);
  }
  writer.Close();
}

namespace {

/// Parses a recording. With `cut` null, a file that ends inside a record is an error; else the
/// frames of every instant wholly before the cut are kept and `*cut` says where it was.
Recording Decode(const std::string& bytes, const std::string& origin,
                 std::optional<std::string>* cut) {
  if (bytes.size() < kMagicSize || std::memcmp(bytes.data(), kMagic, kMagicSize) != 0) {
    throw RecordingError(origin + ": not a .tochrec recording (bad magic)");
  }
  Recording recording;
  bool have_header = false;
  std::size_t offset = kMagicSize;
  for (std::int64_t record = 0; offset < bytes.size(); ++record) {
    const std::string where =
        origin + ": record " + std::to_string(record) + " at byte " + std::to_string(offset);
    internal::RecordFault fault;
    std::string why;
    std::optional<internal::Record> read = internal::ReadRecord(bytes, offset, fault, why);
    if (!read && fault == internal::RecordFault::kCut && cut != nullptr && have_header) {
      *cut = where + ": " + why;  // a writer cut off mid-record
      break;
    }
    if (!read) throw RecordingError(where + ": " + why);
    offset = read->next_offset;
    const std::uint8_t kind = read->kind;
    const std::string& payload = read->payload;
    if (kind == kKindHeader) {
      if (have_header) throw RecordingError(where + ": a second header");
      recording.header = DecodeHeader(payload, where);
      have_header = true;
      continue;
    }
    if (kind != kKindClean && kind != kKindNoisy) continue;  // A kind of a later version.
    if (!have_header) throw RecordingError(where + ": a frame before the header");
    auto& stream = kind == kKindClean ? recording.clean : recording.noisy;
    const char* name = kind == kKindClean ? "clean" : "noisy";
    auto decoded = transports::DecodeFrame(payload);
    if (!decoded.ok()) {
      throw RecordingError(where + " (" + name + " frame " + std::to_string(stream.size()) +
                           "): " + decoded.error().message);
    }
    stream.push_back(std::move(decoded).value());
  }
  if (!have_header) throw RecordingError(origin + ": no header record");
  if (cut != nullptr && recording.clean.size() != recording.noisy.size()) {
    // Cut between the two records of an instant: that instant is not whole.
    const std::size_t whole = std::min(recording.clean.size(), recording.noisy.size());
    if (!*cut) {
      *cut = origin + ": frame " + std::to_string(whole) + " has its " +
             (recording.clean.size() > whole ? "clean" : "noisy") + " record but not its " +
             (recording.clean.size() > whole ? "noisy" : "clean") + " one";
    }
    recording.clean.resize(whole);
    recording.noisy.resize(whole);
  }
  if (recording.clean.size() != recording.noisy.size()) {
    throw RecordingError(origin + ": " + std::to_string(recording.clean.size()) +
                         " clean frames but " + std::to_string(recording.noisy.size()) +
                         " noisy frames (truncated?)");
  }
  return recording;
}

std::string ReadBytes(const std::filesystem::path& path) {
  std::string why;
  std::optional<std::string> bytes = internal::ReadFileBytes(path, why);
  if (!bytes) throw RecordingError(path.string() + ": " + why);
  return std::move(*bytes);
}

}  // namespace

Recording DecodeRecording(const std::string& bytes, const std::string& origin) {
  return Decode(bytes, origin, nullptr);
}

Recording ReadRecording(const std::filesystem::path& path) {
  return DecodeRecording(ReadBytes(path), path.string());
}

CutRecording DecodeRecordingUpToCut(const std::string& bytes, const std::string& origin) {
  CutRecording out;
  out.recording = Decode(bytes, origin, &out.truncated);
  return out;
}

CutRecording ReadRecordingUpToCut(const std::filesystem::path& path) {
  return DecodeRecordingUpToCut(ReadBytes(path), path.string());
}

}  // namespace toch::replay

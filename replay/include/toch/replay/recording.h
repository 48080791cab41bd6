#pragma once

/// The `.tochrec` recording format: one hand-object sequence as two streams of wire frames.
///
/// A recording holds a header and two streams of `transports::FrameMsg` of equal length: `clean`
/// (the ground truth) and `noisy` (what a tracker would send). Frame `i` of both streams describes
/// the same instant (same `seq` and `t_ns`). Frames are stored with the wire codec of
/// `toch/transports/codec.h`, so a recording frame and a wire payload are the same bytes.
///
/// On disk (docs/RECORDING.md) the file is an 8-byte magic followed by length-prefixed records,
/// each `[u32 length][u8 kind][u32 crc32][payload]` (little-endian): first one header record
/// (a msgpack map), then the frames, `clean` and `noisy` records in any interleaving. A writer can
/// therefore append frame by frame and a reader of a truncated file reports the record that was
/// cut. Records of an unknown kind are skipped, so later versions can add streams.

#include <array>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <optional>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

#include "toch/transports/messages.h"

namespace toch::replay {

/// The header version this library writes. A reader accepts versions up to this one.
inline constexpr int kRecordingVersion = 1;
/// The file name extension of recordings, with its dot.
inline constexpr char kRecordingExtension[] = ".tochrec";

/// A recording that cannot be read or written. The message names the file and, for a bad record,
/// its 0-based index (`path: record 12 (clean frame 5): reason`).
class RecordingError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// The phases of a synthetic interaction, in the order they occur.
enum class Phase {
  /// The hand moves towards the object, without contact.
  kApproach,
  /// The fingers close onto the object's surface.
  kGrasp,
  /// (Some sequences only.) The hand lets go and grasps the object elsewhere; the object rests.
  kRegrasp,
  /// The grasp is held while the object moves (the hand is fixed in the object's frame).
  kHold,
  /// The fingers open.
  kRelease,
  /// The hand moves away.
  kRetreat,
};

/// The phases of every synthetic sequence, in order; a recording whose header names no phases
/// has these.
inline constexpr std::array<Phase, 5> kBasePhases = {Phase::kApproach, Phase::kGrasp,
                                                     Phase::kHold, Phase::kRelease,
                                                     Phase::kRetreat};

/// "approach", "grasp", "regrasp", "hold", "release" or "retreat".
const char* PhaseName(Phase phase);
/// The phase named `name` (`PhaseName`), or `std::nullopt`.
std::optional<Phase> PhaseFromName(std::string_view name);

struct RecordingHeader {
  /// Format version of the file; `WriteRecording` always writes `kRecordingVersion`.
  int version = kRecordingVersion;
  /// Nominal frame rate, frames per second. Positive.
  double fps = 30.0;
  /// The seed the sequence was generated from (0 for live recordings).
  std::uint64_t seed = 0;
  /// The dataset split: "train", "val", "test", or empty.
  std::string split;
  /// The noise set of the `noisy` stream ("T0.01", "R-low", "tracker", ...), or empty.
  std::string noise_set;
  /// The object's id, as in every frame's `object.id`.
  std::string object_id;
  /// The object's mesh, relative to the dataset root with '/' separators (`objects/mug_003.ply`).
  std::string object_mesh;
  /// Vertex and face counts of that mesh, to check that the mesh read matches the recording.
  std::int64_t object_num_vertices = 0;
  std::int64_t object_num_faces = 0;
  /// Free-form provenance (`toch synth 0.1.0 family=mug grasp=power`).
  std::string source;
  /// The grasp type of a synthetic sequence ("power", "precision", "lateral"), or empty.
  std::string grasp;
  /// For a synthetic sequence, the first frame of each of its phases in time order
  /// (non-decreasing indices, the first 0); empty otherwise.
  std::vector<std::int64_t> phase_starts;
  /// The names of those phases (`PhaseName`), one per entry of `phase_starts`: `kBasePhases` in
  /// order, with `regrasp` between `grasp` and `hold` where the sequence has one. Empty: the
  /// phases are `kBasePhases` (recordings written before phases were named).
  std::vector<std::string> phase_names;
};

struct Recording {
  RecordingHeader header;
  /// Ground truth, one frame per instant.
  std::vector<transports::FrameMsg> clean;
  /// The same instants as a tracker reports them; `noisy.size() == clean.size()`.
  std::vector<transports::FrameMsg> noisy;
};

/// The phases of `header`, one per entry of `phase_starts` (from `phase_names`, else
/// `kBasePhases`). Precondition: the header is valid.
std::vector<Phase> PhasesOf(const RecordingHeader& header);

/// The phase of frame `index` from `header.phase_starts`. Throws `std::invalid_argument` when
/// the header has no phases.
Phase PhaseOfFrame(const RecordingHeader& header, std::int64_t index);

/// The phase of each of the first `num_frames` frames (`PhaseOfFrame`); empty when the header has
/// no phases (a live recording).
std::vector<Phase> FramePhases(const RecordingHeader& header, std::int64_t num_frames);

/// Every phase, in the order they occur (`Phase`).
inline constexpr std::array<Phase, 6> kAllPhases = {Phase::kApproach, Phase::kGrasp,
                                                    Phase::kRegrasp,  Phase::kHold,
                                                    Phase::kRelease,  Phase::kRetreat};

/// The first frame of `phase`, or `std::nullopt` when the recording has no such phase.
std::optional<std::int64_t> PhaseStart(const RecordingHeader& header, Phase phase);

/// Writes a recording frame by frame. The header is written on construction; every `Append` adds
/// one clean and one noisy record and flushes nothing more than the stream buffer. The destructor
/// closes the file; `Close` reports a failed close.
class RecordingWriter {
 public:
  /// Creates (truncates) `path`. Throws `RecordingError` when the file cannot be opened or the
  /// header is invalid (non-positive `fps`, a wrong `version`, bad `phase_starts`).
  RecordingWriter(const std::filesystem::path& path, const RecordingHeader& header);

  /// Appends frame `i` of both streams. Throws `RecordingError` when a frame fails
  /// `transports::Validate` or the write fails.
  void Append(const transports::FrameMsg& clean, const transports::FrameMsg& noisy);

  /// Flushes and closes. Throws `RecordingError` on failure. Idempotent.
  void Close();

  std::int64_t num_frames() const { return num_frames_; }

 private:
  void WriteRecord(std::uint8_t kind, const std::string& payload);

  std::filesystem::path path_;
  std::ofstream out_;
  std::int64_t num_frames_ = 0;
};

/// Writes `recording` to `path` (`RecordingWriter` over every frame). Throws `RecordingError` for
/// streams of different lengths, invalid frames or a failed write.
void WriteRecording(const std::filesystem::path& path, const Recording& recording);

/// Reads a whole recording. Never crashes on bad bytes: throws `RecordingError` naming the file
/// and the record index for a missing file, a bad magic, a truncated or oversized record, a CRC
/// mismatch, a header or frame that does not decode, frames before the header, or streams of
/// different lengths.
Recording ReadRecording(const std::filesystem::path& path);

/// The bytes of a recording as `WriteRecording` writes them, and their parser, for in-memory use.
/// `origin` names the data in errors.
std::string EncodeRecording(const Recording& recording);
Recording DecodeRecording(const std::string& bytes, const std::string& origin);

/// What a recording cut off mid-write (its writer killed, the disk full) still holds.
struct CutRecording {
  /// The header and the frames of every instant whose clean and noisy records both end before
  /// the cut.
  Recording recording;
  /// Where the file was cut, and what was cut; empty for a whole file.
  std::optional<std::string> truncated;
};

/// Reads a recording that may have been cut off: as `ReadRecording`, except that a file ending
/// inside a frame's record, or between the two records of an instant, is read up to the cut.
/// The analyses read recordings whole (`ReadRecording`); this is for playing what a writer left.
/// Throws `RecordingError` as `ReadRecording` does otherwise, and for a file cut before its
/// header is complete.
CutRecording ReadRecordingUpToCut(const std::filesystem::path& path);
CutRecording DecodeRecordingUpToCut(const std::string& bytes, const std::string& origin);

}  // namespace toch::replay

#pragma once

/// The shape of TOCH's temporal denoising auto-encoder (Zhou et al., ECCV 2022, Section 3.2), as
/// plain options. The network itself lives behind the denoisers (denoiser.h) and the trainer
/// (training.h), so that no torch header reaches a user of this library.
///
/// Per object point the encoder reads 11 inputs: `xyz / r` (3; the point relative to the object's
/// centre, divided by the object's radius `r`), `c`, `y` (3, metres), `d` (metres) and the normal
/// (3). A PointNet block of width `w` maps `x` (P points) to
///
///   h = relu(L3 relu(L2 relu(L1 x))),   g = max_P h,   out = LayerNorm(h + Rh·h + Rg·g),
///
/// the residual conv `R·[h; g]` written as its two halves, so that the global half is one
/// matrix-vector product per frame. The encoder runs blocks of `encoder_widths`, takes the global
/// max per frame, runs a GRU over frames and projects each frame to a `latent_dim` code. The
/// decoder runs a GRU over the codes, tiles its output to every query point next to the point's
/// `xyz / r` and normal, and runs blocks of `decoder_widths`; a linear mask head gives the logit
/// of `c`, and its sigmoid, appended to the features, feeds a last block of `head_width` that
/// yields `y` (3, metres) and `10·d` (1).
///
/// The first layer of the first decoder block reads `[gru; xyz/r; normal]` as two halves: the
/// point half depends only on the object, so a streaming denoiser computes it once per object.
///
/// With `decoder_reads_input` (beyond the paper) each query also reads the noisy input field at its
/// own point, `[c; y; d]` (5), through a third half of the decoder's first layer, and the outputs
/// are residual where the input has a correspondence: `y = c_in·y_in + Δy`, `d = c_in·d_in + Δd`.
/// The latent then carries what the noise did to the whole hand, not the whole field: the model
/// starts near the identity and learns the correction, which is what makes it trainable in an
/// hour on two CPU cores. Off, the decoder is the authors' (a pure auto-encoder).
///
/// With a positive `trace_decay` (beyond the paper; it needs `decoder_reads_input`) each query
/// also reads the *trace* of the input field at its point: an exponentially weighted mean over
/// the past frames (`a^(t-k)` for decay `a`) of `c`, and of `y` and `d` where `c = 1`; the offline
/// model's trace is two-sided (`a^|t-k|` over its window). It enters through a fourth half of the
/// decoder's first layer, and a fifth output `g` (a logit) blends the two bases of the residual:
///
///   w_in = c_in·(1 − σ(g)),   w_tr = [c̄ > 0]·σ(g),
///   y = (w_in·y_in + w_tr·ȳ) / (w_in + w_tr) + Δy   (and so `d`; no base when both are 0).
///
/// A point of an object stays put in the object's frame, so its trace is a per-point temporal
/// filter that the latent alone (one code per frame) cannot carry: the network learns, from the
/// motion the GRUs see, how far to trust it.
///
/// Variants: `kOffline` is the authors' model, with bidirectional GRUs over a window of frames.
/// `kStreaming` is causal: unidirectional GRUs whose hidden states are carried from frame to frame,
/// so that one new frame costs one step of work whatever the length of the stream.

#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "toch/core/sampling.h"
#include "toch/core/status.h"

namespace toch::filter {

enum class NetworkVariant {
  /// Bidirectional GRUs over a whole window (the authors' model).
  kOffline,
  /// Causal, unidirectional GRUs, stepped one frame at a time.
  kStreaming,
};

/// "offline" or "streaming".
std::string_view NetworkVariantName(NetworkVariant variant);
/// Parses the names above; anything else is `std::nullopt`.
std::optional<NetworkVariant> ParseNetworkVariant(std::string_view name);

/// Per-point inputs of the encoder: xyz/r (3), c, y (3), d, normal (3).
inline constexpr int kEncoderInputs = 11;
/// Per-point geometry of a decoder query: xyz/r (3), normal (3).
inline constexpr int kQueryGeometry = 6;
/// Per-point input field of a decoder query (read with `decoder_reads_input`): c, y (3), d.
inline constexpr int kQueryField = 5;
/// Per-point trace of the input field at a decoder query (read with `trace_decay > 0`): mean c,
/// mean y (3) and mean d where c = 1.
inline constexpr int kQueryTrace = 5;

struct NetworkOptions {
  NetworkVariant variant = NetworkVariant::kStreaming;
  /// Widths of the encoder's PointNet blocks (the authors': 32, 64, 128, 256).
  std::vector<int> encoder_widths = {32, 64, 128, 256};
  /// Hidden size of the encoder's GRU, per direction (the authors': 256).
  int encoder_gru_hidden = 256;
  /// Size of the per-frame latent code (the authors': 64).
  int latent_dim = 64;
  /// Hidden size of the decoder's GRU, per direction (the authors': 128).
  int decoder_gru_hidden = 128;
  /// Widths of the decoder's PointNet blocks (the authors': 128, 64, 32).
  std::vector<int> decoder_widths = {128, 64, 32};
  /// Width of the last block, which reads the features and the mask's sigmoid and yields `y` and
  /// `d`.
  int head_width = 32;
  /// Each query reads the input field at its point, and `y` and `d` are residual on it (see
  /// above). False is the authors' decoder.
  bool decoder_reads_input = false;
  /// Decay per frame of the trace each query reads (see above), in `[0, 1)`; 0 is no trace.
  double trace_decay = 0.0;

  /// How the inputs are drawn (stored with the weights, so that inference draws them as training
  /// did). The encoder reads this many of the object's points; all of them when there are fewer.
  int encoder_points = 512;
  /// At most this many decoder queries per frame in training (the authors': 2000).
  int query_points = 512;
  /// Query only the points within this distance (metres, over the object's points) of a point
  /// whose input has `c = 1`: the only points that can be in correspondence once the noise is
  /// undone. Zero queries every point, as the authors do.
  double query_radius = 0.03;

  /// The hand model whose canonical template the field's `y` lives on (`TemplateFingerprint`,
  /// template_map.h), set by training. Empty, as in weights written before it was stored: the
  /// embedded default hand. A stream posed with another model is served through a `TemplateMap`.
  std::string hand_fingerprint;

  /// Every width and point count is positive; both width lists are non-empty; `query_radius` is
  /// finite and >= 0; `trace_decay` is in `[0, 1)`, and positive only with `decoder_reads_input`.
  Status Validate() const;

  /// The options as a JSON object (stored in every weights file) and back. `FromJson` throws
  /// `std::invalid_argument` naming the key for malformed text or invalid options.
  std::string ToJson() const;
  static NetworkOptions FromJson(const std::string& json);
};

/// An object's points as the network sees them: the samples in the object's frame, and the centre
/// and radius that normalise them (`xyz / r` is `(p − centre) / radius`).
struct ObjectGeometry {
  /// `N x 3` points in the object's frame, metres.
  Points3f points;
  /// `N x 3` unit normals.
  Points3f normals;
  /// Centre of the object's bounding box, metres.
  Vec3f centre = Vec3f::Zero();
  /// Largest distance of a mesh vertex from `centre`, metres. Positive.
  float radius = 1.0f;

  int size() const { return static_cast<int>(points.rows()); }

  /// The first `num_points` of `samples` (all when fewer), normalised by `mesh`'s bounding box. The
  /// samples are i.i.d., so any prefix is itself an area-uniform sample.
  static ObjectGeometry FromSamples(const Mesh& mesh, const SurfaceSamples& samples,
                                    int num_points);
  /// `points` and `normals` (of `mesh`'s surface), normalised by `mesh`'s bounding box.
  static ObjectGeometry FromPoints(const Mesh& mesh, Points3f points, Points3f normals);
};

/// The options with the per-point widths (the blocks and the head) scaled to `fraction` (at least
/// 4 each): `0.5` is the "half" model. The GRUs and the latent run once per frame and cost little,
/// so they keep their size.
NetworkOptions ScaledWidths(const NetworkOptions& options, double fraction);

}  // namespace toch::filter

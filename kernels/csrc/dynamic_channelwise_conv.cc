// DynamicChannelwiseConv: the native ONNX Runtime CPU kernel of the dynamic
// channel-wise convolution (BRIEF §3 stage 1, §9). Domain "dfm", op_type
// "DynamicChannelwiseConv", since_version 1.
//
//   inputs   X (N, C, H, W) and W (N, G*K*K, H, W), C divisible by G,
//            both float32 or both float16
//   output   Y (N, C, H, W), X's dtype
//   attrs    kernel_size K (int, odd, default 3), dilation d (int >= 1,
//            default 1); any other attribute (the TensorRT form's
//            plugin_version / plugin_namespace) is ignored
//
//   r = (K-1)/2, zero padding r*d, channel c uses kernel group g = c / (C/G):
//   Y[n,c,h,w] = sum_{i,j} X[n, c, h+(i-r)d, w+(j-r)d] * W[n, g*K*K + i*K + j, h, w]
//
// QLinearDynamicChannelwiseConv (same domain and version): the same convolution
// between quantised tensors, in ONNX's QLinear convention (QLinearConv,
// QLinearAdd), so an INT8 model's DequantizeLinear -> DynamicChannelwiseConv ->
// QuantizeLinear becomes one node (calibration/rewrites.py rule 8):
//
//   inputs   X (N, C, H, W) uint8 or int8, x_scale (float32, one value > 0),
//            x_zero_point (X's type, one value), W (N, G*K*K, H, W) float32,
//            y_scale (float32, one value > 0), y_zero_point (Y's type, one value)
//   output   Y (N, C, H, W) uint8 or int8 (y_zero_point's type)
//   attrs    kernel_size, dilation, as above
//
//   Y = saturate(round_half_even(conv(DQ(X), W) / y_scale) + y_zero_point),
//   DQ(X) = float(int(X) - x_zero_point) * x_scale,
//
// with ONNX Runtime's own DequantizeLinear / QuantizeLinear arithmetic (MLAS: one
// product, one division, the clamp before the rounding, NaN to the lowest value),
// and the float convolution the float kernel computes, in its summation order: so Y
// equals DQ -> DynamicChannelwiseConv -> QuantizeLinear run by ORT bit for bit.
// The tile is dequantised as it is filled; W is read in place; each channel's
// output block is computed in float and quantised as it is written.
//
// QLinearMixture (same domain and version): QLinearMatMul for a short inner
// dimension, the DFM's kernel mixture alpha . bank (calibration/rewrites.py rule 9):
//
//   inputs   A (N, K) uint8 or int8, a_scale, a_zero_point, B (K, L) uint8 or
//            int8, b_scale, b_zero_point, y_scale, y_zero_point (one value each,
//            zero points of their tensor's type), 1 <= K <= 64
//   output   Y (N, L) uint8 or int8 (y_zero_point's type)
//
//   acc[n, j] = sum_k (A[n, k] - a_zero) (B[k, j] - b_zero)   (exact, int32)
//   Y = saturate(round_half_even(float(acc) * s) + y_zero),  s = a_scale * b_scale / y_scale
//
// in ONNX Runtime's QLinearMatMul arithmetic (the float scale product in that order,
// MLAS's requantisation: the clamp before the rounding), so Y equals ORT's
// QLinearMatMul wherever ORT's sum is exact (its AVX2 uint8 x int8 kernel can
// saturate int16 pair sums; this one cannot). ORT's kernel writes the whole
// (N, L) int32 product to a temporary and requantises it in a second pass, which
// costs more than the sum itself at K = 4; this one streams B once and writes Y
// directly (for K = 4 the sums stay in registers, for other K in int32 blocks
// that stay in L1). |acc| <= 64 * 255 * 255 fits int32 with room to spare.
//
// Why the plain C API (OrtCustomOp filled by hand) rather than the C++ API or
// the lite custom-op API: the C++ wrappers report errors by throwing
// Ort::Exception, and an exception must not cross the C ABI into ONNX
// Runtime; the C API returns OrtStatus* from CreateKernelV2/KernelComputeV2,
// which is exactly the "clear error instead of a crash" we want. It also pins
// the API level the library uses: we request API version 17 (the version that
// introduced KernelContext_ParallelFor) and declare OrtCustomOp::version = 17,
// so one build works with every runtime >= 1.17 whatever newer headers it was
// compiled against (the OrtApi table and OrtCustomOp only ever grow at the
// end). And it keeps the compile small and fast (no onnxruntime_cxx_api.h).
//
// Performance layout (per work unit = one batch item, one kernel group, one
// block of output rows):
//   * each channel's input rows for the block are copied (float16: converted)
//     into a zero-padded float tile, so the inner loop has no bounds checks:
//     borders and out-of-range rows read zeros from the tile;
//   * per output row, one pass over the row computes all K*K taps in
//     registers from K contiguous tile rows and K*K contiguous rows of W
//     (restrict pointers, compile-time K for 1/3/5/7, vectorised by the
//     compiler; other K accumulate tap by tap);
//   * for G < C the C/G channels of a group are processed back to back for
//     the same block, so the block's W rows (about K*K*2048 floats) stay in
//     cache and are read from memory once per group, not once per channel;
//   * work units run on ONNX Runtime's own intra-op thread pool through
//     KernelContext_ParallelFor; the split depends only on the shapes, so
//     results are bit-identical for any intra_op_num_threads.
//   * on x86-64 the hot functions are built twice (GCC target_clones):
//     an x86-64-v3 (AVX2, FMA, F16C) version and a baseline version, picked
//     at load time, so the distributable build (-march=x86-64-v2) stays fast.
//     -DDFM_NO_TARGET_CLONES (used with the opt-in -march=native build)
//     turns that off.
//
// CUDA: built with -DDFM_WITH_CUDA (kernels/cuda_build.py, `edge-kernels
// build-op --cuda`) and linked with dynamic_channelwise_conv.cu, the library
// registers the same schema a second time for "CUDAExecutionProvider": the
// same shape checks, then the C launcher dfm_dynamic_channelwise_conv_cuda on
// KernelContext_GetGPUComputeStream's stream with X, W, Y in device memory, so
// a custom-form graph on a CUDA session has no host copies at the fusion points.

#include <onnxruntime_c_api.h>

#if defined(DFM_WITH_CUDA)
#include "dynamic_channelwise_conv_index.h"
#endif

#if defined(__x86_64__) && defined(__GNUC__)
#include <immintrin.h>
#endif
#include <algorithm>
#include <atomic>
#include <climits>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <initializer_list>
#include <mutex>
#include <new>
#include <string>
#include <type_traits>
#include <vector>

namespace {

constexpr uint32_t kApiVersion = 17;  // KernelContext_ParallelFor, KernelComputeV2
static_assert(ORT_API_VERSION >= kApiVersion,
              "onnxruntime headers of API version >= 17 (onnxruntime 1.17) are required");

constexpr const char* kDomain = "dfm";
constexpr const char* kOpName = "DynamicChannelwiseConv";
constexpr const char* kQOpName = "QLinearDynamicChannelwiseConv";
constexpr const char* kMixOpName = "QLinearMixture";

const OrtApi* g_api = nullptr;

// GCC only (Clang spells the x86-64-v3 clone differently): Clang builds the baseline.
#if defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__) && defined(__linux__) && \
    !defined(DFM_NO_TARGET_CLONES)
#define DFM_HOT __attribute__((target_clones("arch=x86-64-v3", "default")))
#else
#define DFM_HOT
#endif

#if defined(__GNUC__)
#define DFM_INLINE inline __attribute__((always_inline))
#define DFM_RESTRICT __restrict__
#else
#define DFM_INLINE inline
#define DFM_RESTRICT
#endif

// ---------------------------------------------------------------------------
// float16 <-> float. _Float16 where the compiler has it (GCC >= 12 / Clang on
// x86-64 and aarch64: hardware conversions under F16C / NEON), otherwise an
// exact software conversion with round-to-nearest-even.

#if defined(__FLT16_MAX__) && !defined(DFM_SOFT_FP16)
using half_t = _Float16;
DFM_INLINE float HalfToFloat(half_t v) { return static_cast<float>(v); }
DFM_INLINE half_t FloatToHalf(float v) { return static_cast<half_t>(v); }
#else
struct half_t {
  uint16_t bits;
};
static_assert(sizeof(half_t) == 2, "half_t must be 2 bytes");

inline float HalfToFloat(half_t v) {
  const uint32_t sign = static_cast<uint32_t>(v.bits & 0x8000u) << 16;
  const uint32_t exponent = (v.bits >> 10) & 0x1fu;
  const uint32_t mantissa = v.bits & 0x3ffu;
  float out;
  if (exponent == 0) {  // zero or subnormal: mantissa * 2^-24, exact in float
    out = static_cast<float>(mantissa) * 5.9604644775390625e-8f;
    return sign ? -out : out;
  }
  uint32_t bits;
  if (exponent == 31) {
    bits = sign | 0x7f800000u | (mantissa << 13);
  } else {
    bits = sign | ((exponent + 112u) << 23) | (mantissa << 13);
  }
  std::memcpy(&out, &bits, sizeof(out));
  return out;
}

inline half_t FloatToHalf(float v) {
  uint32_t f;
  std::memcpy(&f, &v, sizeof(f));
  const uint16_t sign = static_cast<uint16_t>((f >> 16) & 0x8000u);
  const uint32_t mag = f & 0x7fffffffu;
  if (mag >= 0x7f800000u) {  // inf / nan (keep nan quiet)
    const uint16_t nan = mag > 0x7f800000u ? static_cast<uint16_t>(0x200u | ((mag >> 13) & 0x3ffu)) : 0;
    return half_t{static_cast<uint16_t>(sign | 0x7c00u | nan)};
  }
  if (mag >= 0x477ff000u) {  // >= 65520 rounds to infinity
    return half_t{static_cast<uint16_t>(sign | 0x7c00u)};
  }
  if (mag < 0x38800000u) {  // below 2^-14: subnormal half, value / 2^-24 rounded to even
    float a;
    std::memcpy(&a, &mag, sizeof(a));
    return half_t{static_cast<uint16_t>(sign | static_cast<uint16_t>(std::nearbyint(a * 16777216.0f)))};
  }
  const uint32_t rounded = mag + 0xfffu + ((mag >> 13) & 1u) - 0x38000000u;
  return half_t{static_cast<uint16_t>(sign | (rounded >> 13))};
}
#endif

// Row conversions. On x86-64 an F16C version (8 values per instruction) is
// picked at run time when the CPU has it; GCC does not vectorise the scalar
// _Float16 conversions. Both round to nearest even, so they agree bit for bit.

#if defined(__x86_64__) && defined(__GNUC__)
#define DFM_F16C_DISPATCH 1
__attribute__((target("avx,f16c"))) void HalfRowToFloatF16C(const half_t* src, float* dst,
                                                              int64_t n) {
  int64_t i = 0;
  for (; i + 8 <= n; i += 8) {
    const __m128i h = _mm_loadu_si128(reinterpret_cast<const __m128i*>(src + i));
    _mm256_storeu_ps(dst + i, _mm256_cvtph_ps(h));
  }
  for (; i < n; ++i) dst[i] = HalfToFloat(src[i]);
}

__attribute__((target("avx,f16c"))) void FloatRowToHalfF16C(const float* src, half_t* dst,
                                                              int64_t n) {
  int64_t i = 0;
  for (; i + 8 <= n; i += 8) {
    const __m128i h = _mm256_cvtps_ph(_mm256_loadu_ps(src + i), _MM_FROUND_TO_NEAREST_INT);
    _mm_storeu_si128(reinterpret_cast<__m128i*>(dst + i), h);
  }
  for (; i < n; ++i) dst[i] = FloatToHalf(src[i]);
}

bool HasF16C() {
  static const bool has = [] {
    __builtin_cpu_init();
    return __builtin_cpu_supports("avx") && __builtin_cpu_supports("f16c");
  }();
  return has;
}
#endif

void HalfRowToFloat(const half_t* DFM_RESTRICT src, float* DFM_RESTRICT dst, int64_t n) {
#if defined(DFM_F16C_DISPATCH)
  if (HasF16C()) return HalfRowToFloatF16C(src, dst, n);
#endif
  for (int64_t i = 0; i < n; ++i) dst[i] = HalfToFloat(src[i]);
}

void FloatRowToHalf(const float* DFM_RESTRICT src, half_t* DFM_RESTRICT dst, int64_t n) {
#if defined(DFM_F16C_DISPATCH)
  if (HasF16C()) return FloatRowToHalfF16C(src, dst, n);
#endif
  for (int64_t i = 0; i < n; ++i) dst[i] = FloatToHalf(src[i]);
}

// ---------------------------------------------------------------------------
// The problem of one Compute call, shared (read-only) by all work units.

struct Problem {
  int64_t batch = 0, channels = 0, height = 0, width = 0;
  int64_t groups = 0;       // G kernel groups
  int64_t per_group = 0;    // C / G channels sharing one kernel
  int64_t k = 0, dilation = 0, pad = 0;
  int64_t rows = 0;         // output rows per work unit
  int64_t blocks = 0;       // row blocks per plane
  const void* x = nullptr;
  const void* w = nullptr;
  void* y = nullptr;
  bool half = false;
  // QLinearDynamicChannelwiseConv: X and Y are 8-bit with these parameters
  bool quant = false;
  bool x_signed = false, y_signed = false;
  float x_scale = 1.0f, y_scale = 1.0f;
  int32_t x_zero = 0, y_zero = 0;
  std::atomic<bool> failed{false};

  int64_t units() const { return batch * groups * blocks; }
  int64_t tile_width() const { return width + 2 * pad; }
  int64_t tile_rows() const { return rows + 2 * pad; }
};

// One row of 8-bit values dequantised as ORT's DequantizeLinear does:
// float(int(x) - zero) * scale (exact difference, one rounding).
template <typename T>
DFM_INLINE void DequantizeRow(const T* DFM_RESTRICT src, float* DFM_RESTRICT dst, int64_t n,
                              float scale, int32_t zero) {
  for (int64_t i = 0; i < n; ++i) {
    dst[i] = static_cast<float>(static_cast<int32_t>(src[i]) - zero) * scale;
  }
}

// One float row quantised as ORT's QuantizeLinear (MLAS) does: y / scale, clamped
// to [lowest - zero, highest - zero] with NaN to the lower bound (MAXPS's rule),
// rounded half to even, plus zero.
template <typename T>
DFM_INLINE void QuantizeRow(const float* DFM_RESTRICT src, T* DFM_RESTRICT dst, int64_t n,
                            float scale, int32_t zero) {
  constexpr float kLowest = std::is_signed<T>::value ? -128.0f : 0.0f;
  constexpr float kHighest = std::is_signed<T>::value ? 127.0f : 255.0f;
  const float lo = kLowest - static_cast<float>(zero);
  const float hi = kHighest - static_cast<float>(zero);
  for (int64_t i = 0; i < n; ++i) {
    float v = src[i] / scale;
    v = v > lo ? v : lo;
    v = v < hi ? v : hi;
    dst[i] = static_cast<T>(static_cast<int32_t>(std::nearbyint(v)) + zero);
  }
}

// Copies rows [row0, row0 + nrows) of one (H, W) plane into a zero-padded
// float tile of width W + 2*pad; rows outside [0, H) become zero rows. 8-bit
// planes are dequantised with (scale, zero) on the way (padding stays 0.0, the
// zero padding of the dequantised tensor).
template <typename T>
DFM_INLINE void FillTile(float* DFM_RESTRICT tile, const T* DFM_RESTRICT plane, int64_t height,
                         int64_t width, int64_t row0, int64_t nrows, int64_t pad,
                         float scale = 1.0f, int32_t zero = 0) {
  const int64_t tw = width + 2 * pad;
  for (int64_t t = 0; t < nrows; ++t) {
    float* DFM_RESTRICT dst = tile + t * tw;
    const int64_t row = row0 + t;
    if (row < 0 || row >= height) {
      std::memset(dst, 0, static_cast<size_t>(tw) * sizeof(float));
      continue;
    }
    std::memset(dst, 0, static_cast<size_t>(pad) * sizeof(float));
    std::memset(dst + pad + width, 0, static_cast<size_t>(pad) * sizeof(float));
    const T* DFM_RESTRICT src = plane + row * width;
    float* DFM_RESTRICT mid = dst + pad;
    if constexpr (sizeof(T) == sizeof(float)) {
      std::memcpy(mid, src, static_cast<size_t>(width) * sizeof(float));
    } else if constexpr (sizeof(T) == 1) {
      DequantizeRow(src, mid, width, scale, zero);
    } else {
      HalfRowToFloat(src, mid, width);
    }
  }
}

// One output row with a compile-time K: all K*K taps in one pass.
//   x: tile row of tap row i = 0 at output column 0 (tap row i is at x + i*x_step,
//      tap column j at + j*d); w: W row of tap 0 (tap t at w + t*w_step).
template <int K>
DFM_INLINE void RowFixed(float* DFM_RESTRICT y, const float* DFM_RESTRICT x, int64_t x_step,
                         const float* DFM_RESTRICT w, int64_t w_step, int64_t width, int64_t d) {
#pragma GCC ivdep
  for (int64_t c = 0; c < width; ++c) {
    float s = 0.0f;
#pragma GCC unroll 8
    for (int i = 0; i < K; ++i) {
#pragma GCC unroll 8
      for (int j = 0; j < K; ++j) {
        s += x[i * x_step + j * d + c] * w[(i * K + j) * w_step + c];
      }
    }
    y[c] = s;
  }
}

// One output row for any K: accumulate tap by tap (same summation order).
DFM_INLINE void RowGeneric(float* DFM_RESTRICT y, const float* DFM_RESTRICT x, int64_t x_step,
                           const float* DFM_RESTRICT w, int64_t w_step, int64_t width, int64_t d,
                           int64_t k) {
  for (int64_t c = 0; c < width; ++c) y[c] = 0.0f;
  for (int64_t i = 0; i < k; ++i) {
    for (int64_t j = 0; j < k; ++j) {
      const float* DFM_RESTRICT xs = x + i * x_step + j * d;
      const float* DFM_RESTRICT ws = w + (i * k + j) * w_step;
#pragma GCC ivdep
      for (int64_t c = 0; c < width; ++c) y[c] += xs[c] * ws[c];
    }
  }
}

// `nrows` output rows of one channel. tile: padded tile whose row t is image
// row (first output row - pad + t); w: W row of tap 0 of the first output row,
// tap stride w_tap, row stride w_row; y: output rows with stride y_row.
template <int K>
DFM_INLINE void BlockFixed(const float* tile, int64_t tile_w, const float* w, int64_t w_tap,
                           int64_t w_row, float* y, int64_t y_row, int64_t nrows, int64_t width,
                           int64_t d) {
  for (int64_t r = 0; r < nrows; ++r) {
    RowFixed<K>(y + r * y_row, tile + r * tile_w, tile_w * d, w + r * w_row, w_tap, width, d);
  }
}

DFM_INLINE void Block(const float* tile, int64_t tile_w, const float* w, int64_t w_tap,
                      int64_t w_row, float* y, int64_t y_row, int64_t nrows, int64_t width,
                      int64_t d, int64_t k) {
  switch (k) {
    case 1:
      BlockFixed<1>(tile, tile_w, w, w_tap, w_row, y, y_row, nrows, width, d);
      return;
    case 3:
      BlockFixed<3>(tile, tile_w, w, w_tap, w_row, y, y_row, nrows, width, d);
      return;
    case 5:
      BlockFixed<5>(tile, tile_w, w, w_tap, w_row, y, y_row, nrows, width, d);
      return;
    case 7:
      BlockFixed<7>(tile, tile_w, w, w_tap, w_row, y, y_row, nrows, width, d);
      return;
    default:
      for (int64_t r = 0; r < nrows; ++r) {
        RowGeneric(y + r * y_row, tile + r * tile_w, tile_w * d, w + r * w_row, w_tap, width, d, k);
      }
  }
}

struct UnitIndex {
  int64_t n, g, row0, nrows;
};

DFM_INLINE UnitIndex Locate(const Problem& p, int64_t unit) {
  const int64_t b = unit % p.blocks;
  const int64_t rest = unit / p.blocks;
  const int64_t row0 = b * p.rows;
  return UnitIndex{rest / p.groups, rest % p.groups, row0, std::min(p.rows, p.height - row0)};
}

// A work unit's first channel of X and Y, and its group's W rows (tap 0 of the
// unit's first row), in the tensors' element types.
template <typename TX, typename TW, typename TY>
struct UnitData {
  const TX* x;
  const TW* w;
  TY* y;
};

template <typename TX, typename TW, typename TY>
DFM_INLINE UnitData<TX, TW, TY> DataOf(const Problem& p, const UnitIndex& u) {
  const int64_t plane = p.height * p.width;
  const int64_t c0 = u.g * p.per_group;
  return {static_cast<const TX*>(p.x) + (u.n * p.channels + c0) * plane,
          static_cast<const TW*>(p.w) + (u.n * p.groups + u.g) * p.k * p.k * plane +
              u.row0 * p.width,
          static_cast<TY*>(p.y) + (u.n * p.channels + c0) * plane + u.row0 * p.width};
}

// float32 unit: W rows are read in place (the group's block stays in cache
// across its C/G channels), Y is written in place.
DFM_HOT void UnitF32(const Problem& p, int64_t unit, float* tile) {
  const UnitIndex u = Locate(p, unit);
  const int64_t plane = p.height * p.width;
  const auto [x, w, y] = DataOf<float, float, float>(p, u);
  const int64_t tile_w = p.tile_width();
  for (int64_t ci = 0; ci < p.per_group; ++ci) {
    FillTile(tile, x + ci * plane, p.height, p.width, u.row0 - p.pad, u.nrows + 2 * p.pad, p.pad);
    Block(tile, tile_w, w, plane, p.width, y + ci * plane, p.width, u.nrows, p.width, p.dilation,
          p.k);
  }
}

// float16 unit: the block's W rows are converted to float once per group,
// each channel is computed into a float row block and converted back.
DFM_HOT void UnitF16(const Problem& p, int64_t unit, float* tile, float* wbuf, float* ybuf) {
  const UnitIndex u = Locate(p, unit);
  const int64_t plane = p.height * p.width;
  const int64_t kk = p.k * p.k;
  const int64_t block = u.nrows * p.width;
  const auto [x, w, y] = DataOf<half_t, half_t, half_t>(p, u);
  for (int64_t t = 0; t < kk; ++t) HalfRowToFloat(w + t * plane, wbuf + t * block, block);
  const int64_t tile_w = p.tile_width();
  for (int64_t ci = 0; ci < p.per_group; ++ci) {
    FillTile(tile, x + ci * plane, p.height, p.width, u.row0 - p.pad, u.nrows + 2 * p.pad, p.pad);
    Block(tile, tile_w, wbuf, block, p.width, ybuf, p.width, u.nrows, p.width, p.dilation, p.k);
    FloatRowToHalf(ybuf, y + ci * plane, block);
  }
}

// 8-bit unit (QLinearDynamicChannelwiseConv): W rows read in place as in UnitF32,
// each channel's tile dequantised as it is filled, its float row block quantised
// as it is written.
template <typename TX, typename TY>
DFM_INLINE void UnitQTyped(const Problem& p, int64_t unit, float* tile, float* ybuf) {
  const UnitIndex u = Locate(p, unit);
  const int64_t plane = p.height * p.width;
  const int64_t block = u.nrows * p.width;
  const auto [x, w, y] = DataOf<TX, float, TY>(p, u);
  const int64_t tile_w = p.tile_width();
  for (int64_t ci = 0; ci < p.per_group; ++ci) {
    FillTile(tile, x + ci * plane, p.height, p.width, u.row0 - p.pad, u.nrows + 2 * p.pad, p.pad,
             p.x_scale, p.x_zero);
    Block(tile, tile_w, w, plane, p.width, ybuf, p.width, u.nrows, p.width, p.dilation, p.k);
    QuantizeRow(ybuf, y + ci * plane, block, p.y_scale, p.y_zero);
  }
}

DFM_HOT void UnitQ(const Problem& p, int64_t unit, float* tile, float* ybuf) {
  if (p.x_signed) {
    if (p.y_signed) return UnitQTyped<int8_t, int8_t>(p, unit, tile, ybuf);
    return UnitQTyped<int8_t, uint8_t>(p, unit, tile, ybuf);
  }
  if (p.y_signed) return UnitQTyped<uint8_t, int8_t>(p, unit, tile, ybuf);
  return UnitQTyped<uint8_t, uint8_t>(p, unit, tile, ybuf);
}

// ---------------------------------------------------------------------------
// QLinearMixture (header comment): one work unit = one row of A, kMixChunk
// outputs.

constexpr int64_t kMixMaxK = 64;  // calibration/rewrites.py MIXTURE_MAX_K
constexpr int64_t kMixBlock = 1024;
constexpr int64_t kMixChunk = 32768;
constexpr float kRoundMagic = 12582912.0f;  // 1.5 * 2^23

struct MixProblem {
  int64_t rows = 0, depth = 0, cols = 0;  // N, K, L
  int64_t chunks = 0;                     // work units per row of A
  const void* a = nullptr;
  const void* b = nullptr;
  void* y = nullptr;
  bool a_signed = false, b_signed = false, y_signed = false;
  int32_t a_zero = 0, b_zero = 0, y_zero = 0;
  float scale = 1.0f;  // a_scale * b_scale / y_scale

  int64_t units() const { return rows * chunks; }
};

// Y[j] for j in [first, last) of one row: with a compile-time K (KF > 0) in one pass
// (the K sums in registers), otherwise through int32 blocks of kMixBlock outputs.
template <int KF, typename TB, typename TY>
DFM_INLINE void MixRow(const TB* DFM_RESTRICT b, int64_t cols, int64_t depth, int64_t first,
                       int64_t last, const int32_t* coef, int32_t base, float scale,
                       int32_t y_zero, TY* DFM_RESTRICT y) {
  constexpr float kLowest = std::is_signed<TY>::value ? -128.0f : 0.0f;
  constexpr float kHighest = std::is_signed<TY>::value ? 127.0f : 255.0f;
  const float lo = kLowest - static_cast<float>(y_zero);
  const float hi = kHighest - static_cast<float>(y_zero);
  // |v| <= 255 after the clamp: adding and subtracting 1.5 * 2^23 rounds it to an
  // integer, half to even, as CVTPS2DQ does (and vectorises, where nearbyint need not)
  auto requantise = [&](int32_t sum) {
    float v = static_cast<float>(sum) * scale;
    v = v > lo ? v : lo;
    v = v < hi ? v : hi;
    return static_cast<TY>(static_cast<int32_t>((v + kRoundMagic) - kRoundMagic) + y_zero);
  };
  if constexpr (KF > 0) {
    int32_t c[KF];
    for (int k = 0; k < KF; ++k) c[k] = coef[k];
    for (int64_t j = first; j < last; ++j) {
      int32_t sum = base;
      for (int k = 0; k < KF; ++k) sum += c[k] * static_cast<int32_t>(b[k * cols + j]);
      y[j] = requantise(sum);
    }
  } else {
    alignas(64) int32_t acc[kMixBlock];
    for (int64_t j0 = first; j0 < last; j0 += kMixBlock) {
      const int64_t n = std::min(kMixBlock, last - j0);
      for (int64_t i = 0; i < n; ++i) acc[i] = base;
      for (int64_t k = 0; k < depth; ++k) {
        const TB* DFM_RESTRICT brow = b + k * cols + j0;
        const int32_t ck = coef[k];
        for (int64_t i = 0; i < n; ++i) acc[i] += ck * static_cast<int32_t>(brow[i]);
      }
      for (int64_t i = 0; i < n; ++i) y[j0 + i] = requantise(acc[i]);
    }
  }
}

template <typename TA, typename TB, typename TY>
DFM_INLINE void MixUnitTyped(const MixProblem& p, int64_t unit) {
  const int64_t row = unit / p.chunks;
  const int64_t first = (unit % p.chunks) * kMixChunk;
  const int64_t last = std::min(p.cols, first + kMixChunk);
  const TA* a = static_cast<const TA*>(p.a) + row * p.depth;
  const TB* b = static_cast<const TB*>(p.b);
  TY* y = static_cast<TY*>(p.y) + row * p.cols;
  int32_t coef[kMixMaxK];
  int32_t coef_sum = 0;
  for (int64_t k = 0; k < p.depth; ++k) {
    coef[k] = static_cast<int32_t>(a[k]) - p.a_zero;
    coef_sum += coef[k];
  }
  // sum_k coef_k (B_kj - b_zero) = sum_k coef_k B_kj - b_zero sum_k coef_k
  const int32_t base = -p.b_zero * coef_sum;
  // scale and y_zero by value: stores through the 8-bit Y may alias p
  if (p.depth == 4) {  // the DFM's mixture of M = 4 kernels
    MixRow<4>(b, p.cols, p.depth, first, last, coef, base, p.scale, p.y_zero, y);
  } else {
    MixRow<0>(b, p.cols, p.depth, first, last, coef, base, p.scale, p.y_zero, y);
  }
}

template <typename TA, typename TB>
DFM_INLINE void MixUnitB(const MixProblem& p, int64_t unit) {
  if (p.y_signed) return MixUnitTyped<TA, TB, int8_t>(p, unit);
  return MixUnitTyped<TA, TB, uint8_t>(p, unit);
}

template <typename TA>
DFM_INLINE void MixUnitA(const MixProblem& p, int64_t unit) {
  if (p.b_signed) return MixUnitB<TA, int8_t>(p, unit);
  return MixUnitB<TA, uint8_t>(p, unit);
}

DFM_HOT void MixUnitAny(const MixProblem& p, int64_t unit) {
  if (p.a_signed) return MixUnitA<int8_t>(p, unit);
  return MixUnitA<uint8_t>(p, unit);
}

void MixUnit(void* data, size_t unit) noexcept {
  MixUnitAny(*static_cast<const MixProblem*>(data), static_cast<int64_t>(unit));
}

// Per-thread scratch, grown on demand and kept for the thread's lifetime.
struct Scratch {
  std::vector<float> tile, wbuf, ybuf;
};

void RunUnit(void* data, size_t unit) noexcept {
  auto* p = static_cast<Problem*>(data);
  try {
    thread_local Scratch scratch;
    const auto tile_size = static_cast<size_t>(p->tile_rows() * p->tile_width());
    if (scratch.tile.size() < tile_size) scratch.tile.resize(tile_size);
    if (p->half) {
      const auto block = static_cast<size_t>(p->rows * p->width);
      const auto wsize = block * static_cast<size_t>(p->k * p->k);
      if (scratch.wbuf.size() < wsize) scratch.wbuf.resize(wsize);
      if (scratch.ybuf.size() < block) scratch.ybuf.resize(block);
      UnitF16(*p, static_cast<int64_t>(unit), scratch.tile.data(), scratch.wbuf.data(),
              scratch.ybuf.data());
    } else if (p->quant) {
      const auto block = static_cast<size_t>(p->rows * p->width);
      if (scratch.ybuf.size() < block) scratch.ybuf.resize(block);
      UnitQ(*p, static_cast<int64_t>(unit), scratch.tile.data(), scratch.ybuf.data());
    } else {
      UnitF32(*p, static_cast<int64_t>(unit), scratch.tile.data());
    }
  } catch (...) {  // std::bad_alloc: reported by Compute, never thrown into ORT
    p->failed.store(true);
  }
}

// Rows per work unit: large blocks for float32 with G = C (nothing to reuse, fewer
// tile borders), about 2048 pixels (also for float16 and 8-bit, whose float output
// block is a per-thread buffer) when a group's W block is reused across its
// channels (K*K*2048 floats stay in L2), and at least 16 units when the shape
// allows so the thread pool can balance them.
void ChooseBlocks(Problem& p) {
  const int64_t target = (p.per_group == 1 && !p.half && !p.quant) ? 16384 : 2048;
  int64_t rows = std::max<int64_t>(1, std::min(p.height, target / std::max<int64_t>(1, p.width)));
  auto blocks_for = [&](int64_t r) { return (p.height + r - 1) / r; };
  while (rows > 1 && p.batch * p.groups * blocks_for(rows) < 16) rows = (rows + 1) / 2;
  p.rows = rows;
  p.blocks = blocks_for(rows);
}

// ---------------------------------------------------------------------------
// ORT plumbing.

OrtStatus* Fail(OrtErrorCode code, const std::string& message, const char* op = kOpName) {
  return g_api->CreateStatus(code, (std::string(op) + ": " + message).c_str());
}

std::string ShapeText(const std::vector<int64_t>& dims) {
  std::string s = "(";
  for (size_t i = 0; i < dims.size(); ++i) {
    if (i) s += ", ";
    s += std::to_string(dims[i]);
  }
  return s + ")";
}

// Shape and element type of an input tensor.
OrtStatus* InputInfo(const OrtKernelContext* ctx, size_t index, const OrtValue** value,
                     std::vector<int64_t>* dims, ONNXTensorElementDataType* type) {
  if (OrtStatus* s = g_api->KernelContext_GetInput(ctx, index, value)) return s;
  if (*value == nullptr) return Fail(ORT_INVALID_ARGUMENT, "input " + std::to_string(index) + " is missing");
  OrtTensorTypeAndShapeInfo* info = nullptr;
  if (OrtStatus* s = g_api->GetTensorTypeAndShape(*value, &info)) return s;
  size_t rank = 0;
  OrtStatus* s = g_api->GetDimensionsCount(info, &rank);
  if (!s) {
    dims->assign(rank, 0);
    s = g_api->GetDimensions(info, dims->data(), rank);
  }
  if (!s) s = g_api->GetTensorElementType(info, type);
  g_api->ReleaseTensorTypeAndShapeInfo(info);
  return s;
}

// Reads an int attribute, or `fallback` when the node does not carry it.
OrtStatus* IntAttribute(const OrtKernelInfo* info, const char* name, int64_t fallback, int64_t* out) {
  OrtStatus* s = g_api->KernelInfoGetAttribute_int64(info, name, out);
  if (!s) return nullptr;
  g_api->ReleaseStatus(s);
  // Not an int: tell a wrongly typed attribute apart from an absent one.
  float f = 0.0f;
  size_t size = 0;
  OrtStatus* as_float = g_api->KernelInfoGetAttribute_float(info, name, &f);
  OrtStatus* as_string = as_float ? g_api->KernelInfoGetAttribute_string(info, name, nullptr, &size) : nullptr;
  const bool present = as_float == nullptr || as_string == nullptr;
  if (as_float) g_api->ReleaseStatus(as_float);
  if (as_string) g_api->ReleaseStatus(as_string);
  if (present) {
    return Fail(ORT_INVALID_ARGUMENT, std::string("attribute ") + name +
                                          " must be an int (ONNX AttributeProto type INT)");
  }
  *out = fallback;
  return nullptr;
}

struct Kernel {
  int64_t k = 3;
  int64_t dilation = 1;
  bool half = false;
  bool cuda = false;  // registered for CUDAExecutionProvider: X, W, Y are device pointers
  bool quant = false;  // QLinearDynamicChannelwiseConv
  bool mixture = false;  // QLinearMixture
};

constexpr const char* kCpuProvider = "CPUExecutionProvider";
constexpr const char* kCudaProvider = "CUDAExecutionProvider";
constexpr size_t kMaxInputs = 8;

// One registered kernel: the op's name, its element type per input and of its
// output, and its provider.
struct OpDef {
  OrtCustomOp op;
  const char* name;
  size_t inputs;
  ONNXTensorElementDataType input[kMaxInputs];
  ONNXTensorElementDataType output;
  const char* provider;
};

OrtStatus* ORT_API_CALL CreateKernel(const OrtCustomOp* op, const OrtApi*, const OrtKernelInfo* info,
                                     void** kernel) noexcept {
  try {
    int64_t k = 3, dilation = 1;
    if (OrtStatus* s = IntAttribute(info, "kernel_size", 3, &k)) return s;
    if (OrtStatus* s = IntAttribute(info, "dilation", 1, &dilation)) return s;
    if (k < 1 || k % 2 == 0) {
      return Fail(ORT_INVALID_ARGUMENT,
                  "attribute kernel_size must be an odd integer >= 1, got " + std::to_string(k));
    }
    if (dilation < 1) {
      return Fail(ORT_INVALID_ARGUMENT,
                  "attribute dilation must be an integer >= 1, got " + std::to_string(dilation));
    }
    if ((k - 1) / 2 > INT32_MAX / dilation) {
      return Fail(ORT_INVALID_ARGUMENT, "kernel_size * dilation is too large");
    }
    auto* kern = new Kernel;
    kern->k = k;
    kern->dilation = dilation;
    const auto* def = reinterpret_cast<const OpDef*>(op);
    kern->half = def->input[0] == ONNX_TENSOR_ELEMENT_DATA_TYPE_FLOAT16;
    kern->cuda = def->provider == kCudaProvider;
    kern->quant = std::strcmp(def->name, kQOpName) == 0;
    kern->mixture = std::strcmp(def->name, kMixOpName) == 0;
    *kernel = kern;
    return nullptr;
  } catch (const std::bad_alloc&) {
    return Fail(ORT_FAIL, "out of memory creating the kernel");
  }
}

#if defined(DFM_WITH_CUDA)
// The CUDA-provider kernel: same checks as the CPU one (Compute), then the launcher
// on ORT's compute stream; errors come back as a status, never as an exception.
OrtStatus* LaunchCuda(const Problem& p, OrtKernelContext* ctx) {
  void* stream = nullptr;
  if (OrtStatus* s = g_api->KernelContext_GetGPUComputeStream(ctx, &stream)) return s;
  const int err = dfm_dynamic_channelwise_conv_cuda(
      p.x, p.w, p.y, p.batch, p.channels, p.groups, p.height, p.width, p.k, p.dilation,
      p.half ? 1 : 0, static_cast<CUstream_st*>(stream));
  if (err != 0) {
    return Fail(ORT_FAIL, std::string("CUDA launch failed: ") + dfm_cuda_error_string(err));
  }
  return nullptr;
}
#else
OrtStatus* LaunchCuda(const Problem&, OrtKernelContext*) {
  return Fail(ORT_FAIL, "this build of the dfm library has no CUDA kernel");
}
#endif

// The shape checks both ops share; on success `p` holds the problem's sizes.
OrtStatus* CheckShapes(const Kernel& kern, const std::vector<int64_t>& xd,
                       const std::vector<int64_t>& wd, Problem* p) {
  const char* op = kern.quant ? kQOpName : kOpName;
  if (xd.size() != 4) {
    return Fail(ORT_INVALID_ARGUMENT,
                "input X must be 4-D (N, C, H, W), got shape " + ShapeText(xd), op);
  }
  if (wd.size() != 4) {
    return Fail(ORT_INVALID_ARGUMENT,
                "input W must be 4-D (N, G*K*K, H, W), got shape " + ShapeText(wd), op);
  }
  const int64_t kk = kern.k * kern.k;
  if (wd[0] != xd[0]) {
    return Fail(ORT_INVALID_ARGUMENT, "batch mismatch: X " + ShapeText(xd) + " has N=" +
                                          std::to_string(xd[0]) + ", W " + ShapeText(wd) +
                                          " has N=" + std::to_string(wd[0]), op);
  }
  if (wd[2] != xd[2] || wd[3] != xd[3]) {
    return Fail(ORT_INVALID_ARGUMENT, "spatial size mismatch: X " + ShapeText(xd) + " is " +
                                          std::to_string(xd[2]) + "x" + std::to_string(xd[3]) +
                                          ", W " + ShapeText(wd) + " is " +
                                          std::to_string(wd[2]) + "x" + std::to_string(wd[3]), op);
  }
  if (wd[1] % kk != 0 || wd[1] == 0) {
    return Fail(ORT_INVALID_ARGUMENT,
                "W has " + std::to_string(wd[1]) +
                    " channels, not a positive multiple of kernel_size^2 = " + std::to_string(kk) +
                    " (W must be (N, G*K*K, H, W) with K = kernel_size = " +
                    std::to_string(kern.k) + ")", op);
  }
  const int64_t groups = wd[1] / kk;
  if (xd[1] % groups != 0) {
    return Fail(ORT_INVALID_ARGUMENT,
                "X has C=" + std::to_string(xd[1]) + " channels, not divisible by the G=" +
                    std::to_string(groups) + " kernel groups of W (" + std::to_string(wd[1]) +
                    " channels / kernel_size^2 " + std::to_string(kk) + ")", op);
  }
  p->batch = xd[0];
  p->channels = xd[1];
  p->height = xd[2];
  p->width = xd[3];
  p->groups = groups;
  p->per_group = xd[1] / groups;
  p->k = kern.k;
  p->dilation = kern.dilation;
  p->pad = (kern.k - 1) / 2 * kern.dilation;
  p->half = kern.half;
  return nullptr;
}

// Y with X's shape, and the data of X, W and Y into `p`; *empty: Y has no elements.
OrtStatus* BindData(OrtKernelContext* ctx, const OrtValue* xv, const OrtValue* wv,
                    const std::vector<int64_t>& xd, Problem* p, bool* empty) {
  OrtValue* yv = nullptr;
  if (OrtStatus* s = g_api->KernelContext_GetOutput(ctx, 0, xd.data(), xd.size(), &yv)) return s;
  *empty = xd[0] == 0 || xd[1] == 0 || xd[2] == 0 || xd[3] == 0;
  if (*empty) return nullptr;
  void* xdata = nullptr;
  void* wdata = nullptr;
  if (OrtStatus* s = g_api->GetTensorMutableData(const_cast<OrtValue*>(xv), &xdata)) return s;
  if (OrtStatus* s = g_api->GetTensorMutableData(const_cast<OrtValue*>(wv), &wdata)) return s;
  if (OrtStatus* s = g_api->GetTensorMutableData(yv, &p->y)) return s;
  p->x = xdata;
  p->w = wdata;
  return nullptr;
}

// Runs the work units on ORT's intra-op pool.
OrtStatus* RunUnits(Problem& p, OrtKernelContext* ctx) {
  ChooseBlocks(p);
  if (OrtStatus* s = g_api->KernelContext_ParallelFor(ctx, RunUnit, static_cast<size_t>(p.units()),
                                                      0, &p)) {
    return s;
  }
  if (p.failed.load()) return Fail(ORT_FAIL, "out of memory for the per-thread scratch buffers");
  return nullptr;
}

OrtStatus* Compute(const Kernel& kern, OrtKernelContext* ctx) {
  size_t count = 0;
  if (OrtStatus* s = g_api->KernelContext_GetInputCount(ctx, &count)) return s;
  if (count != 2) {
    return Fail(ORT_INVALID_ARGUMENT, "expects 2 inputs (X, W), got " + std::to_string(count));
  }
  const OrtValue* xv = nullptr;
  const OrtValue* wv = nullptr;
  std::vector<int64_t> xd, wd;
  ONNXTensorElementDataType xt{}, wt{};
  if (OrtStatus* s = InputInfo(ctx, 0, &xv, &xd, &xt)) return s;
  if (OrtStatus* s = InputInfo(ctx, 1, &wv, &wd, &wt)) return s;
  const ONNXTensorElementDataType want =
      kern.half ? ONNX_TENSOR_ELEMENT_DATA_TYPE_FLOAT16 : ONNX_TENSOR_ELEMENT_DATA_TYPE_FLOAT;
  if (xt != want || wt != want) {
    return Fail(ORT_INVALID_ARGUMENT, "X and W must both be float32 or both float16");
  }
  Problem p;
  if (OrtStatus* s = CheckShapes(kern, xd, wd, &p)) return s;
  bool empty = false;
  if (OrtStatus* s = BindData(ctx, xv, wv, xd, &p, &empty)) return s;
  if (empty) return nullptr;
  if (kern.cuda) return LaunchCuda(p, ctx);
  return RunUnits(p, ctx);
}

bool IsEightBit(ONNXTensorElementDataType t) {
  return t == ONNX_TENSOR_ELEMENT_DATA_TYPE_UINT8 || t == ONNX_TENSOR_ELEMENT_DATA_TYPE_INT8;
}

// A scale or zero point: one value of `want` (rank 0, or any rank with one element).
OrtStatus* ScalarInput(OrtKernelContext* ctx, size_t index, const char* name,
                       ONNXTensorElementDataType want, const void** data,
                       const char* op = kQOpName) {
  const OrtValue* v = nullptr;
  std::vector<int64_t> dims;
  ONNXTensorElementDataType t{};
  if (OrtStatus* s = InputInfo(ctx, index, &v, &dims, &t)) return s;
  int64_t count = 1;
  for (int64_t d : dims) count *= d;
  if (count != 1) {
    return Fail(ORT_INVALID_ARGUMENT, std::string(name) + " must hold one value (per-tensor "
                                      "quantisation), got shape " + ShapeText(dims), op);
  }
  if (t != want) {
    return Fail(ORT_INVALID_ARGUMENT, std::string(name) + " has the wrong element type " +
                                          "(scales float32, zero points their tensor's type)", op);
  }
  void* ptr = nullptr;
  if (OrtStatus* s = g_api->GetTensorMutableData(const_cast<OrtValue*>(v), &ptr)) return s;
  *data = ptr;
  return nullptr;
}

int32_t ZeroValue(const void* data, bool is_signed) {
  return is_signed ? static_cast<int32_t>(*static_cast<const int8_t*>(data))
                   : static_cast<int32_t>(*static_cast<const uint8_t*>(data));
}

// QLinearDynamicChannelwiseConv (header comment): X, x_scale, x_zero_point, W,
// y_scale, y_zero_point -> Y.
OrtStatus* ComputeQ(const Kernel& kern, OrtKernelContext* ctx) {
  size_t count = 0;
  if (OrtStatus* s = g_api->KernelContext_GetInputCount(ctx, &count)) return s;
  if (count != 6) {
    return Fail(ORT_INVALID_ARGUMENT, "expects 6 inputs (X, x_scale, x_zero_point, "
                                      "W, y_scale, y_zero_point), got " + std::to_string(count), kQOpName);
  }
  const OrtValue* xv = nullptr;
  const OrtValue* wv = nullptr;
  std::vector<int64_t> xd, wd;
  ONNXTensorElementDataType xt{}, wt{};
  if (OrtStatus* s = InputInfo(ctx, 0, &xv, &xd, &xt)) return s;
  if (OrtStatus* s = InputInfo(ctx, 3, &wv, &wd, &wt)) return s;
  if (!IsEightBit(xt) || wt != ONNX_TENSOR_ELEMENT_DATA_TYPE_FLOAT) {
    return Fail(ORT_INVALID_ARGUMENT, "X must be uint8 or int8 and W float32", kQOpName);
  }
  // Y's type is y_zero_point's (the QLinear convention)
  const OrtValue* zyv = nullptr;
  std::vector<int64_t> zyd;
  ONNXTensorElementDataType yt{};
  if (OrtStatus* s = InputInfo(ctx, 5, &zyv, &zyd, &yt)) return s;
  if (!IsEightBit(yt)) {
    return Fail(ORT_INVALID_ARGUMENT, "y_zero_point must be uint8 or int8", kQOpName);
  }
  const void *sx = nullptr, *zx = nullptr, *sy = nullptr, *zy = nullptr;
  if (OrtStatus* s = ScalarInput(ctx, 1, "x_scale", ONNX_TENSOR_ELEMENT_DATA_TYPE_FLOAT, &sx)) return s;
  if (OrtStatus* s = ScalarInput(ctx, 2, "x_zero_point", xt, &zx)) return s;
  if (OrtStatus* s = ScalarInput(ctx, 4, "y_scale", ONNX_TENSOR_ELEMENT_DATA_TYPE_FLOAT, &sy)) return s;
  if (OrtStatus* s = ScalarInput(ctx, 5, "y_zero_point", yt, &zy)) return s;
  Problem p;
  if (OrtStatus* s = CheckShapes(kern, xd, wd, &p)) return s;
  p.quant = true;
  p.x_signed = xt == ONNX_TENSOR_ELEMENT_DATA_TYPE_INT8;
  p.y_signed = yt == ONNX_TENSOR_ELEMENT_DATA_TYPE_INT8;
  p.x_scale = *static_cast<const float*>(sx);
  p.y_scale = *static_cast<const float*>(sy);
  p.x_zero = ZeroValue(zx, p.x_signed);
  p.y_zero = ZeroValue(zy, p.y_signed);
  if (!(p.x_scale > 0.0f) || !(p.y_scale > 0.0f) || !std::isfinite(p.x_scale) ||
      !std::isfinite(p.y_scale)) {
    return Fail(ORT_INVALID_ARGUMENT, "x_scale and y_scale must be finite and > 0", kQOpName);
  }
  bool empty = false;
  if (OrtStatus* s = BindData(ctx, xv, wv, xd, &p, &empty)) return s;
  if (empty) return nullptr;
  return RunUnits(p, ctx);
}

// QLinearMixture (header comment): A, a_scale, a_zero_point, B, b_scale,
// b_zero_point, y_scale, y_zero_point -> Y.
OrtStatus* ComputeMix(OrtKernelContext* ctx) {
  size_t count = 0;
  if (OrtStatus* s = g_api->KernelContext_GetInputCount(ctx, &count)) return s;
  if (count != 8) {
    return Fail(ORT_INVALID_ARGUMENT, "expects 8 inputs (A, a_scale, a_zero_point, B, b_scale, "
                                      "b_zero_point, y_scale, y_zero_point), got " +
                                          std::to_string(count), kMixOpName);
  }
  const OrtValue *av = nullptr, *bv = nullptr, *zyv = nullptr;
  std::vector<int64_t> ad, bd, zyd;
  ONNXTensorElementDataType at{}, bt{}, yt{};
  if (OrtStatus* s = InputInfo(ctx, 0, &av, &ad, &at)) return s;
  if (OrtStatus* s = InputInfo(ctx, 3, &bv, &bd, &bt)) return s;
  if (OrtStatus* s = InputInfo(ctx, 7, &zyv, &zyd, &yt)) return s;
  if (!IsEightBit(at) || !IsEightBit(bt) || !IsEightBit(yt)) {
    return Fail(ORT_INVALID_ARGUMENT, "A, B and y_zero_point must be uint8 or int8", kMixOpName);
  }
  if (ad.size() != 2 || bd.size() != 2 || ad[1] != bd[0] || ad[1] < 1 || ad[1] > kMixMaxK) {
    return Fail(ORT_INVALID_ARGUMENT, "A must be (N, K) and B (K, L) with 1 <= K <= " +
                                          std::to_string(kMixMaxK) + ", got A " + ShapeText(ad) +
                                          " and B " + ShapeText(bd), kMixOpName);
  }
  const void *sa = nullptr, *za = nullptr, *sb = nullptr, *zb = nullptr, *sy = nullptr,
             *zy = nullptr;
  constexpr ONNXTensorElementDataType f = ONNX_TENSOR_ELEMENT_DATA_TYPE_FLOAT;
  if (OrtStatus* s = ScalarInput(ctx, 1, "a_scale", f, &sa, kMixOpName)) return s;
  if (OrtStatus* s = ScalarInput(ctx, 2, "a_zero_point", at, &za, kMixOpName)) return s;
  if (OrtStatus* s = ScalarInput(ctx, 4, "b_scale", f, &sb, kMixOpName)) return s;
  if (OrtStatus* s = ScalarInput(ctx, 5, "b_zero_point", bt, &zb, kMixOpName)) return s;
  if (OrtStatus* s = ScalarInput(ctx, 6, "y_scale", f, &sy, kMixOpName)) return s;
  if (OrtStatus* s = ScalarInput(ctx, 7, "y_zero_point", yt, &zy, kMixOpName)) return s;
  const float a_scale = *static_cast<const float*>(sa);
  const float b_scale = *static_cast<const float*>(sb);
  const float y_scale = *static_cast<const float*>(sy);
  for (float v : {a_scale, b_scale, y_scale}) {
    if (!(v > 0.0f) || !std::isfinite(v)) {
      return Fail(ORT_INVALID_ARGUMENT, "a_scale, b_scale and y_scale must be finite and > 0",
                  kMixOpName);
    }
  }
  MixProblem p;
  p.rows = ad[0];
  p.depth = ad[1];
  p.cols = bd[1];
  p.a_signed = at == ONNX_TENSOR_ELEMENT_DATA_TYPE_INT8;
  p.b_signed = bt == ONNX_TENSOR_ELEMENT_DATA_TYPE_INT8;
  p.y_signed = yt == ONNX_TENSOR_ELEMENT_DATA_TYPE_INT8;
  p.a_zero = ZeroValue(za, p.a_signed);
  p.b_zero = ZeroValue(zb, p.b_signed);
  p.y_zero = ZeroValue(zy, p.y_signed);
  p.scale = a_scale * b_scale / y_scale;  // QLinearMatMul's order
  const int64_t ydims[2] = {p.rows, p.cols};
  OrtValue* yv = nullptr;
  if (OrtStatus* s = g_api->KernelContext_GetOutput(ctx, 0, ydims, 2, &yv)) return s;
  if (p.rows == 0 || p.cols == 0) return nullptr;
  void* ptr = nullptr;
  if (OrtStatus* s = g_api->GetTensorMutableData(const_cast<OrtValue*>(av), &ptr)) return s;
  p.a = ptr;
  if (OrtStatus* s = g_api->GetTensorMutableData(const_cast<OrtValue*>(bv), &ptr)) return s;
  p.b = ptr;
  if (OrtStatus* s = g_api->GetTensorMutableData(yv, &p.y)) return s;
  p.chunks = (p.cols + kMixChunk - 1) / kMixChunk;
  return g_api->KernelContext_ParallelFor(ctx, MixUnit, static_cast<size_t>(p.units()), 0, &p);
}

OrtStatus* ORT_API_CALL KernelCompute(void* kernel, OrtKernelContext* ctx) noexcept {
  try {
    const auto& kern = *static_cast<const Kernel*>(kernel);
    if (kern.mixture) return ComputeMix(ctx);
    return kern.quant ? ComputeQ(kern, ctx) : Compute(kern, ctx);
  } catch (const std::bad_alloc&) {
    return Fail(ORT_FAIL, "out of memory");
  }
}

void ORT_API_CALL KernelDestroy(void* kernel) noexcept { delete static_cast<Kernel*>(kernel); }

const OpDef& Def(const OrtCustomOp* op) { return *reinterpret_cast<const OpDef*>(op); }
const char* ORT_API_CALL GetName(const OrtCustomOp* op) noexcept { return Def(op).name; }
const char* ORT_API_CALL GetExecutionProviderType(const OrtCustomOp* op) noexcept {
  return Def(op).provider;
}
ONNXTensorElementDataType ORT_API_CALL GetInputType(const OrtCustomOp* op, size_t i) noexcept {
  return i < Def(op).inputs ? Def(op).input[i] : ONNX_TENSOR_ELEMENT_DATA_TYPE_UNDEFINED;
}
ONNXTensorElementDataType ORT_API_CALL GetOutputType(const OrtCustomOp* op, size_t) noexcept {
  return Def(op).output;
}
size_t ORT_API_CALL GetInputTypeCount(const OrtCustomOp* op) noexcept { return Def(op).inputs; }
size_t ORT_API_CALL GetOutputTypeCount(const OrtCustomOp*) noexcept { return 1; }
OrtCustomOpInputOutputCharacteristic ORT_API_CALL GetCharacteristic(const OrtCustomOp*, size_t) noexcept {
  return INPUT_OUTPUT_REQUIRED;
}
OrtMemType ORT_API_CALL GetInputMemoryType(const OrtCustomOp*, size_t) noexcept {
  return OrtMemTypeDefault;
}
int ORT_API_CALL GetVariadicMinArity(const OrtCustomOp*) noexcept { return 1; }
int ORT_API_CALL GetVariadicHomogeneity(const OrtCustomOp*) noexcept { return 1; }
int ORT_API_CALL GetStartVersion(const OrtCustomOp*) noexcept { return 1; }
int ORT_API_CALL GetEndVersion(const OrtCustomOp*) noexcept { return INT_MAX; }

// One OrtCustomOp per kernel; those of one name are merged by ORT into one
// schema (a type constraint per input and output index) and ORT picks the kernel
// by the node's types.
OpDef MakeOp(const char* name, std::initializer_list<ONNXTensorElementDataType> inputs,
             ONNXTensorElementDataType output, const char* provider) {
  OpDef def;
  std::memset(&def.op, 0, sizeof(def.op));
  def.name = name;
  def.inputs = 0;
  for (ONNXTensorElementDataType t : inputs) def.input[def.inputs++] = t;
  def.output = output;
  def.provider = provider;
  OrtCustomOp& op = def.op;
  op.version = kApiVersion;
  op.GetName = GetName;
  op.GetExecutionProviderType = GetExecutionProviderType;
  op.GetInputType = GetInputType;
  op.GetInputTypeCount = GetInputTypeCount;
  op.GetOutputType = GetOutputType;
  op.GetOutputTypeCount = GetOutputTypeCount;
  op.KernelDestroy = KernelDestroy;
  op.GetInputCharacteristic = GetCharacteristic;
  op.GetOutputCharacteristic = GetCharacteristic;
  op.GetInputMemoryType = GetInputMemoryType;
  op.GetVariadicInputMinArity = GetVariadicMinArity;
  op.GetVariadicInputHomogeneity = GetVariadicHomogeneity;
  op.GetVariadicOutputMinArity = GetVariadicMinArity;
  op.GetVariadicOutputHomogeneity = GetVariadicHomogeneity;
  op.CreateKernelV2 = CreateKernel;
  op.KernelComputeV2 = KernelCompute;
  op.GetStartVersion = GetStartVersion;
  op.GetEndVersion = GetEndVersion;
  return def;
}

OpDef FloatOp(ONNXTensorElementDataType type, const char* provider) {
  return MakeOp(kOpName, {type, type}, type, provider);
}

// QLinearDynamicChannelwiseConv: X, x_scale, x_zero_point, W, y_scale, y_zero_point -> Y.
OpDef QuantOp(ONNXTensorElementDataType x, ONNXTensorElementDataType y) {
  constexpr ONNXTensorElementDataType f = ONNX_TENSOR_ELEMENT_DATA_TYPE_FLOAT;
  return MakeOp(kQOpName, {x, f, x, f, f, y}, y, kCpuProvider);
}

// QLinearMixture: A, a_scale, a_zero_point, B, b_scale, b_zero_point, y_scale,
// y_zero_point -> Y.
OpDef MixOp(ONNXTensorElementDataType a, ONNXTensorElementDataType b,
            ONNXTensorElementDataType y) {
  constexpr ONNXTensorElementDataType f = ONNX_TENSOR_ELEMENT_DATA_TYPE_FLOAT;
  return MakeOp(kMixOpName, {a, f, a, b, f, b, f, y}, y, kCpuProvider);
}

// The domain is created once and shared by every session options object the
// library is registered with; it must outlive all sessions, so it is never
// released (the library is never unloaded while ORT may still use it).
#if defined(DFM_WITH_CUDA)
constexpr int kOpCount = 16;
#else
constexpr int kOpCount = 14;
#endif

// Every kernel the library registers: DynamicChannelwiseConv (float32, float16) x
// (CPU[, CUDA]); QLinearDynamicChannelwiseConv (uint8, int8) -> (uint8, int8) on CPU;
// QLinearMixture (uint8, int8) x (uint8, int8) -> (uint8, int8) on CPU.
void MakeOps(OpDef* ops) {
  constexpr ONNXTensorElementDataType u8 = ONNX_TENSOR_ELEMENT_DATA_TYPE_UINT8;
  constexpr ONNXTensorElementDataType s8 = ONNX_TENSOR_ELEMENT_DATA_TYPE_INT8;
  ops[0] = FloatOp(ONNX_TENSOR_ELEMENT_DATA_TYPE_FLOAT, kCpuProvider);
  ops[1] = FloatOp(ONNX_TENSOR_ELEMENT_DATA_TYPE_FLOAT16, kCpuProvider);
  ops[2] = QuantOp(u8, u8);
  ops[3] = QuantOp(u8, s8);
  ops[4] = QuantOp(s8, u8);
  ops[5] = QuantOp(s8, s8);
  int at = 6;
  for (auto a : {u8, s8}) {
    for (auto b : {u8, s8}) {
      for (auto y : {u8, s8}) ops[at++] = MixOp(a, b, y);
    }
  }
#if defined(DFM_WITH_CUDA)
  ops[14] = FloatOp(ONNX_TENSOR_ELEMENT_DATA_TYPE_FLOAT, kCudaProvider);
  ops[15] = FloatOp(ONNX_TENSOR_ELEMENT_DATA_TYPE_FLOAT16, kCudaProvider);
#endif
}

const char* TypeName(ONNXTensorElementDataType t) {
  switch (t) {
    case ONNX_TENSOR_ELEMENT_DATA_TYPE_FLOAT16: return "float16";
    case ONNX_TENSOR_ELEMENT_DATA_TYPE_UINT8: return "uint8";
    case ONNX_TENSOR_ELEMENT_DATA_TYPE_INT8: return "int8";
    default: return "float32";
  }
}

OpDef g_ops[kOpCount];
OrtCustomOpDomain* g_domain = nullptr;
std::mutex g_domain_mutex;

OrtStatus* Domain(OrtCustomOpDomain** out) {
  std::lock_guard<std::mutex> lock(g_domain_mutex);
  if (g_domain == nullptr) {
    MakeOps(g_ops);
    OrtCustomOpDomain* domain = nullptr;
    if (OrtStatus* s = g_api->CreateCustomOpDomain(kDomain, &domain)) return s;
    OrtStatus* s = nullptr;
    for (int i = 0; i < kOpCount && !s; ++i) s = g_api->CustomOpDomain_Add(domain, &g_ops[i].op);
    if (s) {
      g_api->ReleaseCustomOpDomain(domain);
      return s;
    }
    g_domain = domain;
  }
  *out = g_domain;
  return nullptr;
}

}  // namespace

// The kernels this build registers, read through the same OrtCustomOp callbacks ORT
// calls: "DynamicChannelwiseConv/CPUExecutionProvider/float32;...;
// QLinearDynamicChannelwiseConv/CPUExecutionProvider/uint8->int8;...;
// QLinearMixture/CPUExecutionProvider/uint8xint8->uint8;..." (the input type; for
// the QLinear op X's type -> Y's, for the mixture A's x B's -> Y's; for tests and
// `edge-kernels`; no ORT API needed).
extern "C" __attribute__((visibility("default"))) const char* DfmKernelList() {
  static std::string list;
  static std::once_flag once;
  std::call_once(once, [] {
    OpDef ops[kOpCount];
    MakeOps(ops);
    for (OpDef& def : ops) {
      const OrtCustomOp& op = def.op;
      const bool quant = std::strcmp(op.GetName(&op), kQOpName) == 0;
      const bool mixture = std::strcmp(op.GetName(&op), kMixOpName) == 0;
      list += std::string(op.GetName(&op)) + "/" + op.GetExecutionProviderType(&op) + "/" +
              TypeName(op.GetInputType(&op, 0)) +
              (mixture ? std::string("x") + TypeName(op.GetInputType(&op, 3)) : "") +
              (quant || mixture ? std::string("->") + TypeName(op.GetOutputType(&op, 0)) : "") +
              ";";
    }
  });
  return list.c_str();
}

extern "C" __attribute__((visibility("default"))) OrtStatus* ORT_API_CALL
RegisterCustomOps(OrtSessionOptions* options, const OrtApiBase* api_base) {
  const OrtApi* api = api_base->GetApi(kApiVersion);
  if (api == nullptr) {
    // Too old a runtime: API version 1 always exists and can still make a status.
    const OrtApi* v1 = api_base->GetApi(1);
    const std::string message =
        std::string("dfm custom-op library: onnxruntime ") + api_base->GetVersionString() +
        " is too old; DynamicChannelwiseConv needs onnxruntime >= 1.17 (pip install -U onnxruntime)";
    return v1 ? v1->CreateStatus(ORT_FAIL, message.c_str()) : nullptr;
  }
  g_api = api;
  try {
    OrtCustomOpDomain* domain = nullptr;
    if (OrtStatus* s = Domain(&domain)) return s;
    return g_api->AddCustomOpDomain(options, domain);
  } catch (...) {
    return g_api->CreateStatus(ORT_FAIL, "dfm custom-op library: registration failed (out of memory)");
  }
}

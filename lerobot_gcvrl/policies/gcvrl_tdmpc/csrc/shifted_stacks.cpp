// DrQ-shifted frame stacks straight from uint8 windows: one pass that replicate-pads, crops, stacks, appends the goal,
// scales to [0, 1], casts and lays the result out NHWC. PyTorch does the same in ~10 strided copies (uint8 -> float,
// pad, crop, cat, layout change), ~4x slower at the CPU config; see world_model.shifted_stacks for the reference.
//
// frames (B, T, C, h, w) uint8 contiguous; goal (B, Tg, C, h, w) uint8 contiguous or empty; sample, frame, goal_frame,
// top, left (N,) int64: crop i takes frames frame[i] .. frame[i] + fs - 1 (and goal goal_frame[i]) of sample
// sample[i], shifted by (top[i] - pad, left[i] - pad) with edge pixels repeated. Output (N, h, w, K), K = fs*C (+ C).
// Values are float(v) / 255 rounded to the output dtype, the numbers of the float32 path.
#include <torch/extension.h>

#include <algorithm>
#include <vector>

namespace {

template <typename out_t>
void fill_stacks(const uint8_t* frames, const uint8_t* goal, int64_t T, int64_t Tg, int64_t C, int64_t h, int64_t w,
                 const int64_t* sample, const int64_t* frame, const int64_t* goal_frame, const int64_t* top,
                 const int64_t* left, int64_t N, int64_t fs, int64_t pad, out_t* out) {
  out_t lut[256];
  for (int v = 0; v < 256; ++v) lut[v] = static_cast<out_t>(static_cast<float>(v) / 255.0f);
  const int64_t K = fs * C + (goal != nullptr ? C : 0), hw = h * w;
  std::vector<int64_t> cols(w);
  for (int64_t i = 0; i < N; ++i) {
    const int64_t dy = top[i] - pad, dx = left[i] - pad;
    for (int64_t x = 0; x < w; ++x) cols[x] = std::min(std::max(x + dx, int64_t{0}), w - 1);
    for (int64_t y = 0; y < h; ++y) {
      const int64_t sy = std::min(std::max(y + dy, int64_t{0}), h - 1);
      out_t* row = out + (i * h + y) * w * K;
      // One source row per output channel; writes stride K (measured faster than K contiguous writes per pixel).
      for (int64_t k = 0; k < K; ++k) {
        const uint8_t* src = k < fs * C
            ? frames + ((sample[i] * T + frame[i] + k / C) * C + k % C) * hw + sy * w
            : goal + ((sample[i] * Tg + goal_frame[i]) * C + (k - fs * C)) * hw + sy * w;
        out_t* dst = row + k;
        for (int64_t x = 0; x < w; ++x) dst[x * K] = lut[src[cols[x]]];
      }
    }
  }
}

}  // namespace

torch::Tensor shifted_stacks_uint8(torch::Tensor frames, torch::Tensor goal, torch::Tensor sample, torch::Tensor frame,
                                   torch::Tensor goal_frame, torch::Tensor top, torch::Tensor left, int64_t fs,
                                   int64_t pad, bool bf16) {
  TORCH_CHECK(frames.dim() == 5 && frames.scalar_type() == torch::kUInt8 && frames.is_contiguous() &&
              frames.device().is_cpu(), "frames must be a contiguous uint8 CPU tensor (B, T, C, h, w)");
  const bool has_goal = goal.numel() > 0;
  TORCH_CHECK(!has_goal || (goal.dim() == 5 && goal.scalar_type() == torch::kUInt8 && goal.is_contiguous() &&
              goal.size(0) == frames.size(0) && goal.size(2) == frames.size(2) && goal.size(3) == frames.size(3) &&
              goal.size(4) == frames.size(4)), "goal must be a contiguous uint8 (B, Tg, C, h, w) like frames");
  for (const auto& t : {sample, frame, goal_frame, top, left})
    TORCH_CHECK(t.scalar_type() == torch::kInt64 && t.is_contiguous() && t.numel() == sample.numel(),
                "index tensors must be contiguous int64 of one length");
  const int64_t T = frames.size(1), C = frames.size(2), h = frames.size(3), w = frames.size(4);
  const int64_t N = sample.numel(), K = fs * C + (has_goal ? C : 0);
  auto out = torch::empty({N, h, w, K}, frames.options().dtype(bf16 ? torch::kBFloat16 : torch::kFloat32));
  const uint8_t* g = has_goal ? goal.data_ptr<uint8_t>() : nullptr;
  const int64_t Tg = has_goal ? goal.size(1) : 1;
  if (bf16) {
    fill_stacks<c10::BFloat16>(frames.data_ptr<uint8_t>(), g, T, Tg, C, h, w, sample.data_ptr<int64_t>(),
                               frame.data_ptr<int64_t>(), goal_frame.data_ptr<int64_t>(), top.data_ptr<int64_t>(),
                               left.data_ptr<int64_t>(), N, fs, pad, out.data_ptr<c10::BFloat16>());
  } else {
    fill_stacks<float>(frames.data_ptr<uint8_t>(), g, T, Tg, C, h, w, sample.data_ptr<int64_t>(),
                       frame.data_ptr<int64_t>(), goal_frame.data_ptr<int64_t>(), top.data_ptr<int64_t>(),
                       left.data_ptr<int64_t>(), N, fs, pad, out.data_ptr<float>());
  }
  return out;
}

PYBIND11_MODULE(TORCH_EXTENSION_NAME, m) {
  m.def("shifted_stacks_uint8", &shifted_stacks_uint8, "DrQ-shifted frame stacks from uint8 windows (NHWC)");
}

#include "runtime/retargeter.h"

#include "platform/process_stats.h"

namespace sr {

namespace {

int round_up_to(int value, int multiple) { return (value + multiple - 1) / multiple * multiple; }

}  // namespace

Status resolve_output_geometry(const RetargetSettings& s, OutputGeometry* out) {
  OutputGeometry g;
  Size display = s.target_eye_display;
  OutLayout layout = s.out_layout;
  if (layout == OutLayout::kSame) {
    layout = s.eyes == 1 ? OutLayout::kLeft : [&] {
      switch (s.same_layout) {
        case StereoLayout::kSbsHalf: return OutLayout::kSbsHalf;
        case StereoLayout::kTab: return OutLayout::kTab;
        case StereoLayout::kTabHalf: return OutLayout::kTabHalf;
        default: return OutLayout::kSbs;
      }
    }();
  }
  switch (layout) {
    case OutLayout::kLeft: g.packing = StereoLayout::kMono; g.eyes = 1; g.eye_source = {0, 0}; break;
    case OutLayout::kRight: g.packing = StereoLayout::kMono; g.eyes = 1; g.eye_source = {1, 1}; break;
    case OutLayout::kSbs: g.packing = StereoLayout::kSbs; g.eyes = 2; break;
    case OutLayout::kSbsHalf: g.packing = StereoLayout::kSbsHalf; g.eyes = 2; break;
    case OutLayout::kTab: g.packing = StereoLayout::kTab; g.eyes = 2; break;
    case OutLayout::kTabHalf: g.packing = StereoLayout::kTabHalf; g.eyes = 2; break;
    case OutLayout::kSame: break;
  }
  if (s.eyes == 1 && (g.eyes == 2 || g.eye_source[0] == 1))
    return invalid_argument(std::string("the input is mono: --out-layout ") + out_layout_name(s.out_layout) +
                            " needs two eyes (use same or left)");
  if (g.packing == StereoLayout::kSbsHalf) display.width = round_up_to(display.width, 4);
  if (g.packing == StereoLayout::kTabHalf) display.height = round_up_to(display.height, 4);
  g.eye.display = display;
  g.eye.stored = stored_eye_size(g.packing, display);
  g.packed = packed_size(g.packing, display);
  *out = g;
  return Status::ok();
}

Status Retargeter::open(const RetargetSettings& settings) {
  settings_ = settings;
  SR_RETURN_IF_ERROR(resolve_output_geometry(settings, &geometry_));
  int cols = settings.grid_cols, rows = settings.grid_rows;
  if (cols <= 0 || rows <= 0) default_grid(settings.source_eye.display, &cols, &rows);
  // The baselines need no lookahead: one slot in use and one being filled.
  ring_.clear();
  ring_.resize(2);
  for (Slot& slot : ring_)
    for (int e = 0; e < settings.eyes; ++e)
      slot.eye[e].allocate(settings.source_eye.stored.width, settings.source_eye.stored.height);
  for (int e = 0; e < geometry_.eyes; ++e) {
    meshes_[e].allocate(cols, rows);
    out_eye_[e].allocate(geometry_.eye.stored.width, geometry_.eye.stored.height);
  }
  packed_.allocate(geometry_.packed.width, geometry_.packed.height);
  reset();
  stats_ = RetargetStats{};
  return Status::ok();
}

void Retargeter::reset() {
  ring_head_ = 0;
  ring_count_ = 0;
  slot_open_ = false;
  flushing_ = false;
}

Status Retargeter::input_slot(Image420** left, Image420** right) {
  if (ring_.empty()) return internal_error("retargeter used before open()");
  if (ring_count_ == static_cast<int>(ring_.size())) return Status::again();
  Slot& slot = ring_[(ring_head_ + ring_count_) % ring_.size()];
  *left = &slot.eye[0];
  *right = settings_.eyes == 2 ? &slot.eye[1] : nullptr;
  slot_open_ = true;
  return Status::ok();
}

Status Retargeter::commit_input(int64_t pts) {
  if (!slot_open_) return internal_error("commit_input() without input_slot()");
  ring_[(ring_head_ + ring_count_) % ring_.size()].pts = pts;
  ++ring_count_;
  slot_open_ = false;
  ++stats_.frames_in;
  return Status::ok();
}

Status Retargeter::pull(const Image420** frame, int64_t* pts) {
  if (ring_count_ == 0) return flushing_ ? Status::eof() : Status::again();
  Slot& slot = ring_[ring_head_];

  const double t0 = platform::monotonic_seconds();
  for (int e = 0; e < geometry_.eyes; ++e)
    make_baseline_mesh(settings_.method, settings_.source_eye.display, geometry_.eye.display, &meshes_[e]);
  const double t1 = platform::monotonic_seconds();
  for (int e = 0; e < geometry_.eyes; ++e) {
    RenderStats render_stats;
    out_eye_[e].fill();
    render_mesh_reference(slot.eye[geometry_.eye_source[e]], settings_.source_eye.display, meshes_[e],
                          out_eye_[e], &render_stats);
    stats_.uncovered_pixels += render_stats.uncovered_pixels;
  }
  pack_eyes(out_eye_[0], out_eye_[geometry_.eyes - 1], geometry_.packing, packed_);
  const double t2 = platform::monotonic_seconds();
  stats_.solve_seconds += t1 - t0;
  stats_.render_seconds += t2 - t1;

  *frame = &packed_;
  *pts = slot.pts;
  ring_head_ = (ring_head_ + 1) % static_cast<int>(ring_.size());
  --ring_count_;
  ++stats_.frames_out;
  return Status::ok();
}

}  // namespace sr

#include "runtime/analysis/people_cue.h"

#include <algorithm>
#include <bit>
#include <cmath>

namespace sr::analysis {
namespace {

constexpr const char* kFrontalFile = "lbpcascades/lbpcascade_frontalface_improved.xml";
constexpr const char* kProfileFile = "lbpcascades/lbpcascade_profileface.xml";

// Boxes in float frame pixels, for the tracker.
struct Box {
  float x, y, w, h;
};

Box box_of(const CascadeDetection& d) {
  return {static_cast<float>(d.x), static_cast<float>(d.y), static_cast<float>(d.w), static_cast<float>(d.h)};
}

float iou(const Box& a, const Box& b) {
  const float iw = std::min(a.x + a.w, b.x + b.w) - std::max(a.x, b.x);
  const float ih = std::min(a.y + a.h, b.y + b.h) - std::max(a.y, b.y);
  if (iw <= 0 || ih <= 0) return 0;
  const float inter = iw * ih;
  return inter / (a.w * a.h + b.w * b.h - inter);
}

// Whether candidate `c` may continue track `t`, and how well: the IoU, or -1
// when it may not. A candidate whose centre lies within half the track's size
// of the track's centre continues it too (at a face's size a few pixels of
// motion already break the IoU), as long as neither box is twice the other.
float match_score(const Box& t, const Box& c, float min_iou) {
  const float overlap = iou(t, c);
  if (overlap >= min_iou) return overlap;
  const float dx = std::fabs((c.x + 0.5f * c.w) - (t.x + 0.5f * t.w));
  const float dy = std::fabs((c.y + 0.5f * c.h) - (t.y + 0.5f * t.h));
  const bool similar = c.w <= 2 * t.w && t.w <= 2 * c.w && c.h <= 2 * t.h && t.h <= 2 * c.h;
  if (similar && dx <= 0.5f * t.w && dy <= 0.5f * t.h) return overlap;
  return -1;
}

uint32_t low_bits(int n) { return n >= 32 ? ~0u : (1u << n) - 1; }

bool in_range(float v, float lo, float hi) { return v >= lo && v <= hi; }  // false for NaN

}  // namespace

Status PeopleCue::open(const PeopleCueSettings& s) {
  open_ = false;
  available_ = false;
  warning_.clear();
  auto bad = [](const std::string& what) { return invalid_argument("people cue: " + what); };
  if (s.width < 1 || s.height < 1 || s.width > 8192 || s.height > 8192)
    return bad("frame size " + std::to_string(s.width) + "x" + std::to_string(s.height) + " outside 1..8192");
  if (s.detect_every < 1 || s.detect_every > 1000)
    return bad("detect_every " + std::to_string(s.detect_every) + " outside 1..1000");
  if (!(s.scale_factor > 1.0) || !(s.scale_factor <= 4.0))
    return bad("scale_factor " + std::to_string(s.scale_factor) + " outside (1, 4]");
  if (s.min_face < 0 || s.min_face > 8192) return bad("min_face " + std::to_string(s.min_face) + " outside 0..8192");
  if (s.frontal_min_neighbors < 1 || s.frontal_min_neighbors > 1000 || s.profile_min_neighbors < 1 ||
      s.profile_min_neighbors > 1000)
    return bad("min_neighbors outside 1..1000 (ungrouped raw hits are not faces)");
  auto byte_range = [](int lo, int hi) { return lo >= 0 && hi <= 255 && lo <= hi; };
  if (!byte_range(s.skin_cb_min, s.skin_cb_max) || !byte_range(s.skin_cr_min, s.skin_cr_max))
    return bad("skin chroma range not within 0..255 with min <= max");
  if (!in_range(s.min_skin_share, 0, 1)) return bad("min_skin_share outside [0, 1]");
  if (s.confirm_runs < 1 || s.confirm_runs > 32 || s.confirm_hits < 1 || s.confirm_hits > s.confirm_runs)
    return bad("confirmation needs 1 <= confirm_hits <= confirm_runs <= 32");
  if (s.death_runs < 1 || s.death_runs > 100000) return bad("death_runs " + std::to_string(s.death_runs) + " < 1");
  if (!(s.min_iou > 0) || !(s.min_iou <= 1)) return bad("min_iou outside (0, 1]");
  if (!(s.smoothing > 0) || !(s.smoothing <= 1)) return bad("smoothing outside (0, 1]");
  if (s.max_tracks < 1 || s.max_tracks > 256) return bad("max_tracks " + std::to_string(s.max_tracks) + " outside 1..256");
  // The region holds the face box: it starts at or before it and ends at or after it.
  if (!in_range(s.region_left, -100, 0) || !in_range(s.region_right, 1, 100) || !in_range(s.region_top, -100, 0) ||
      !in_range(s.region_bottom, 1, 100))
    return bad("person region must contain the face box (left, top in [-100, 0]; right, bottom in [1, 100])");
  if (!in_range(s.face_value, 0, 1) || !in_range(s.body_value, 0, 1)) return bad("map values outside [0, 1]");

  settings_ = s;
  mirrored_.assign(static_cast<size_t>(s.width) * s.height, 0);
  candidates_.assign(kMaxCandidates, CascadeDetection{});
  raw_.assign(kMaxCandidates, CascadeDetection{});
  candidate_used_.assign(kMaxCandidates, 0);
  tracks_.assign(s.max_tracks, Track{});
  track_matched_.assign(s.max_tracks, 0);
  pair_score_.assign(static_cast<size_t>(kMaxCandidates) * s.max_tracks, 0.0f);
  stats_ = PeopleCueStats{};
  source_ = nullptr;
  track_count_ = 0;
  candidate_count_ = 0;
  frame_index_ = 0;
  open_ = true;

  // The cascades. Without them the cue is off, not broken: the retargeter
  // still works, it only protects people less.
  Cascade frontal, profile;
  for (const auto& [file, cascade] : {std::pair{kFrontalFile, &frontal}, std::pair{kProfileFile, &profile}}) {
    const Status st = load_cascade(s.cascade_dir + "/" + file, cascade);
    if (!st.is_ok()) {
      warning_ = "people cue off: " + st.message();
      return Status::ok();
    }
  }
  CascadeSettings cs;
  cs.scale_factor = s.scale_factor;
  cs.min_width = cs.min_height = s.min_face;
  cs.min_neighbors = s.frontal_min_neighbors;
  SR_RETURN_IF_ERROR(frontal_.open(frontal, s.width, s.height, cs));
  cs.min_neighbors = s.profile_min_neighbors;
  SR_RETURN_IF_ERROR(profile_.open(profile, s.width, s.height, cs));
  available_ = true;
  return Status::ok();
}

void PeopleCue::reset() {
  track_count_ = 0;
  candidate_count_ = 0;
  frame_index_ = 0;  // the first frame of the new scene is searched at once
}

int PeopleCue::tracks() const {
  int n = 0;
  for (int i = 0; i < track_count_; ++i) n += tracks_[i].confirmed ? 1 : 0;
  return n;
}

float PeopleCue::skin_share(const uint8_t* u, const uint8_t* v, const CascadeDetection& box) const {
  const int w = settings_.width, h = settings_.height;
  const int x0 = std::clamp(box.x + box.w / 4, 0, w), x1 = std::clamp(box.x + box.w - box.w / 4, 0, w);
  const int y0 = std::clamp(box.y + box.h / 4, 0, h), y1 = std::clamp(box.y + box.h - box.h / 4, 0, h);
  if (x1 <= x0 || y1 <= y0) return 0;
  const PeopleCueSettings& s = settings_;
  int skin = 0;
  for (int y = y0; y < y1; ++y) {
    const uint8_t* cb = u + static_cast<size_t>(y) * w;
    const uint8_t* cr = v + static_cast<size_t>(y) * w;
    for (int x = x0; x < x1; ++x)
      skin += (cb[x] >= s.skin_cb_min && cb[x] <= s.skin_cb_max && cr[x] >= s.skin_cr_min && cr[x] <= s.skin_cr_max);
  }
  return static_cast<float>(skin) / static_cast<float>((x1 - x0) * (y1 - y0));
}

void PeopleCue::add_hits(const CascadeDetection* hits, int count, bool mirrored, const uint8_t* u, const uint8_t* v) {
  for (int i = 0; i < count; ++i) {
    ++stats_.raw_detections;
    CascadeDetection d = hits[i];
    if (mirrored) d.x = settings_.width - d.x - d.w;
    // A box partly outside the frame (a test's) is clipped; an empty one is no face.
    const int x0 = std::max(d.x, 0), y0 = std::max(d.y, 0);
    const int x1 = std::min(d.x + d.w, settings_.width), y1 = std::min(d.y + d.h, settings_.height);
    if (x1 <= x0 || y1 <= y0) continue;
    d = {x0, y0, x1 - x0, y1 - y0, d.neighbors};
    if (skin_share(u, v, d) < settings_.min_skin_share) {
      ++stats_.skin_rejected;
      continue;
    }
    if (candidate_count_ == kMaxCandidates) {
      ++stats_.candidates_dropped;
      continue;
    }
    candidates_[candidate_count_++] = d;
  }
}

void PeopleCue::detection_run(const uint8_t* y, const uint8_t* u, const uint8_t* v) {
  ++stats_.detection_runs;
  candidate_count_ = 0;
  const int w = settings_.width, h = settings_.height;
  if (source_) {
    const int n = std::clamp(source_(y, raw_.data(), kMaxCandidates), 0, kMaxCandidates);
    add_hits(raw_.data(), n, false, u, v);
    return;
  }
  // The frames are checked in open(): detect() cannot fail here.
  (void)frontal_.detect(y, w, h, w);
  add_hits(frontal_.detections(), frontal_.detection_count(), false, u, v);
  (void)profile_.detect(y, w, h, w);
  add_hits(profile_.detections(), profile_.detection_count(), false, u, v);
  if (settings_.mirror_profile) {
    for (int r = 0; r < h; ++r) {
      const uint8_t* src = y + static_cast<size_t>(r) * w;
      std::reverse_copy(src, src + w, mirrored_.data() + static_cast<size_t>(r) * w);
    }
    (void)profile_.detect(mirrored_.data(), w, h, w);
    add_hits(profile_.detections(), profile_.detection_count(), true, u, v);
  }
}

void PeopleCue::track(int candidate_count) {
  const PeopleCueSettings& s = settings_;
  const int nt = track_count_, nc = candidate_count;
  for (int c = 0; c < nc; ++c) candidate_used_[c] = 0;
  for (int t = 0; t < nt; ++t) track_matched_[t] = 0;
  for (int t = 0; t < nt; ++t) {
    const Box tb = box_of(tracks_[t].last);
    for (int c = 0; c < nc; ++c) pair_score_[t * kMaxCandidates + c] = match_score(tb, box_of(candidates_[c]), s.min_iou);
  }
  // Greedy matching, best pair first; ties go to the earlier track, then the
  // earlier candidate, so the result never depends on anything but the input.
  for (;;) {
    int best_t = -1, best_c = -1;
    float best = -1;
    for (int t = 0; t < nt; ++t) {
      if (track_matched_[t]) continue;
      for (int c = 0; c < nc; ++c) {
        if (candidate_used_[c]) continue;
        const float score = pair_score_[t * kMaxCandidates + c];
        if (score > best) {
          best = score;
          best_t = t;
          best_c = c;
        }
      }
    }
    if (best_t < 0) break;
    track_matched_[best_t] = 1;
    candidate_used_[best_c] = 1;
    Track& tr = tracks_[best_t];
    tr.last = candidates_[best_c];
    const Box d = box_of(tr.last);
    const float a = s.smoothing;
    tr.x += a * (d.x - tr.x);
    tr.y += a * (d.y - tr.y);
    tr.w += a * (d.w - tr.w);
    tr.h += a * (d.h - tr.h);
  }
  for (int t = 0; t < nt; ++t) {
    Track& tr = tracks_[t];
    tr.history = (tr.history << 1) | (track_matched_[t] ? 1u : 0u);
    tr.misses = track_matched_[t] ? 0 : tr.misses + 1;
  }
  // The candidates left over start tracks, unless they repeat a face this run
  // already found (the frontal and the profile cascade on one face).
  for (int c = 0; c < nc; ++c) {
    if (candidate_used_[c]) continue;
    const Box d = box_of(candidates_[c]);
    bool duplicate = false;
    for (int t = 0; t < track_count_ && !duplicate; ++t) {
      const bool found_now = t >= nt || track_matched_[t];
      duplicate = found_now && match_score(box_of(tracks_[t].last), d, s.min_iou) >= 0;
    }
    if (duplicate) continue;
    if (track_count_ == s.max_tracks) {
      ++stats_.candidates_dropped;
      continue;
    }
    Track& tr = tracks_[track_count_++];
    tr = Track{d.x, d.y, d.w, d.h, candidates_[c], 1u, 0, false};
    ++stats_.tracks_started;
  }
  // Confirmation (it holds until death), death, and the tentative tracks that
  // can no longer be confirmed: fewer than confirm_hits - 1 hits in their last
  // confirm_runs - 1 runs, so even a hit in the next run would not do.
  const uint32_t window = low_bits(s.confirm_runs), previous = low_bits(s.confirm_runs - 1);
  int kept = 0;
  for (int t = 0; t < track_count_; ++t) {
    Track& tr = tracks_[t];
    if (!tr.confirmed && std::popcount(tr.history & window) >= s.confirm_hits) {
      tr.confirmed = true;
      ++stats_.tracks_confirmed;
    }
    const bool dead = tr.confirmed ? tr.misses >= s.death_runs
                                   : std::popcount(tr.history & previous) + 1 < s.confirm_hits;
    if (!dead) tracks_[kept++] = tr;
  }
  track_count_ = kept;
}

void PeopleCue::draw(float* people) const {
  const PeopleCueSettings& s = settings_;
  const int w = s.width, h = s.height;
  std::fill(people, people + static_cast<size_t>(w) * h, 0.0f);
  auto fill_max = [&](float fx0, float fy0, float fx1, float fy1, float value) {
    const int x0 = std::clamp(static_cast<int>(std::lround(fx0)), 0, w);
    const int x1 = std::clamp(static_cast<int>(std::lround(fx1)), 0, w);
    const int y0 = std::clamp(static_cast<int>(std::lround(fy0)), 0, h);
    const int y1 = std::clamp(static_cast<int>(std::lround(fy1)), 0, h);
    for (int y = y0; y < y1; ++y) {
      float* row = people + static_cast<size_t>(y) * w;
      for (int x = x0; x < x1; ++x) row[x] = std::max(row[x], value);
    }
  };
  for (int t = 0; t < track_count_; ++t) {
    const Track& tr = tracks_[t];
    if (!tr.confirmed) continue;
    fill_max(tr.x + s.region_left * tr.w, tr.y + s.region_top * tr.h, tr.x + s.region_right * tr.w,
             tr.y + s.region_bottom * tr.h, s.body_value);
    fill_max(tr.x, tr.y, tr.x + tr.w, tr.y + tr.h, s.face_value);
  }
}

void PeopleCue::update(const uint8_t* y, const uint8_t* u, const uint8_t* v, float* people) {
  if (!open_) return;
  ++stats_.frames;
  const bool searched = available_ || source_;
  if (searched && frame_index_ % settings_.detect_every == 0) {
    detection_run(y, u, v);
    track(candidate_count_);
  }
  ++frame_index_;
  draw(people);  // no tracks when the cue is off: zeros
}

}  // namespace sr::analysis

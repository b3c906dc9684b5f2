#pragma once
// The foreground objects of a synthetic clip as a boxes file (format
// "stereoretarget-objects", docs/EVAL.md): the object truth the evaluation
// reads for real clips from hand-drawn boxes, here taken from the exact
// truth, so the synthetic suite is measured the same way.
//
// Each object's box in a frame is the truth's `bbox` of its visible mask in
// the LEFT eye. Keys are written where the motion changes (the first and
// last frame of each visible stretch and every frame whose step differs from
// the one before), so the file's linear interpolation gives back every
// frame's box exactly; a frame where the object has no visible pixel (off
// screen, hidden, or outside its scene) starts a null key.
//
// Thread safety: plain functions on values.
#include <string>

#include "platform/status.h"
#include "tools/sample/truth.h"

namespace sr::sample {

// The document for `truth`; `clip` and `source` fill the keys of that name.
std::string boxes_to_json(const TruthFile& truth, const std::string& clip, const std::string& source);
// Writes "<path>.partial" and renames it to `path`.
Status save_boxes(const TruthFile& truth, const std::string& clip, const std::string& source, const std::string& path);

}  // namespace sr::sample

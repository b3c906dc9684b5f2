#pragma once
// Red-cyan anaglyph packing (--out-layout anaglyph | anaglyph-dubois): the
// two rendered eyes become one frame of the eye's size, for viewing with
// red (left eye) / cyan (right eye) glasses on an ordinary screen.
//
// Both eyes are converted from limited-range YUV 4:2:0 to R'G'B', combined,
// and converted back; output chroma is the average over each 2x2 block of
// the combined pixels' chroma (4:2:0 cannot carry more).
//
// * kColour: the plain "colour" anaglyph, R' from the left eye, G' and B'
//   from the right.
// * kDubois: Eric Dubois' least-squares red-cyan projection, applied to
//   linear-light RGB (sRGB transfer), clamped to [0, 1]: fewer ghosts and
//   truer colours through real filters than plain channel selection.
//
// Deterministic (double arithmetic, no contraction), allocation-free,
// reentrant.
#include "platform/image.h"
#include "platform/status.h"

namespace sr {

enum class AnaglyphKind { kColour, kDubois };
// The YUV <-> RGB matrix of the video (limited range in both cases).
enum class YuvMatrix { kBt601, kBt709 };

// Combines `left` and `right` (same size) into `out`, which must already be
// allocated at that size. kInvalidArgument (and `out` untouched) when the
// sizes differ or an image is empty.
Status make_anaglyph(const Image420& left, const Image420& right, AnaglyphKind kind, YuvMatrix matrix,
                     Image420& out);

}  // namespace sr
